"""Open a bag (directory or bare .mcap) and say what is in it, cut segments included.

Reading is `rosbags`' AnyReader over the segments metadata.yaml lists, so nothing here is
needed to read our bags; what this adds is the recorder's failure mode: a segment that was
being written when the recorder was killed sits in `<name>_<k>.active/` without an MCAP footer.
`open_bag` names it, and counts the messages of its complete chunks (readable with the `mcap`
stream reader), instead of failing or silently ignoring it.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection

from .bag_writer import ACTIVE_SUFFIX


class BagError(Exception):
    """A path that is not a readable bag, with the reason."""


@dataclass(frozen=True)
class CutSegment:
    """A segment left open by a killed recorder."""

    path: Path
    recoverable_messages: int  # messages in its complete chunks
    closed: bool = False       # complete, but not yet listed in metadata.yaml

    def describe(self) -> str:
        if self.closed:
            return (f"segment {self.path.name} is complete but not listed in metadata.yaml "
                    f"(recorder killed while closing it); {self.recoverable_messages} "
                    f"messages, readable as a bare .mcap, not read with the bag")
        return (f"segment {self.path.name} is cut (recorder killed while writing it: no MCAP "
                f"footer); {self.recoverable_messages} messages in complete chunks, not read")


@dataclass(frozen=True)
class TopicSummary:
    name: str
    msgtype: str
    count: int
    rate_hz: float
    rihs01: str
    qos: tuple = ()


@dataclass
class BagSummary:
    path: Path
    files: list[Path]
    size_bytes: int
    start_ns: int
    end_ns: int
    topics: list[TopicSummary]
    cut: list[CutSegment] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)


def _recoverable(path: Path) -> int:
    """Messages in the complete chunks of a truncated MCAP file."""
    count = 0
    try:
        with path.open("rb") as f:
            for record in StreamReader(f, emit_chunks=False).records:
                count += isinstance(record, Message)
    except (McapError, EOFError, ValueError, OSError, AssertionError, KeyError):
        pass
    return count


def cut_segments(bag: Path) -> list[CutSegment]:
    """The segments of `bag` that were never closed, and closed ones metadata.yaml does not
    list yet (a kill between moving a closed segment into place and rewriting the metadata:
    complete, readable as a bare .mcap, but not part of the bag's reading)."""
    if not bag.is_dir():
        return []
    cut = [CutSegment(f, _recoverable(f))
           for d in sorted(bag.glob(f"*{ACTIVE_SUFFIX}")) for f in sorted(d.glob("*.mcap"))]
    meta = bag / "metadata.yaml"
    if meta.exists():
        try:
            info = yaml.safe_load(meta.read_text()) or {}
            listed = set(info.get("rosbag2_bagfile_information", {})
                         .get("relative_file_paths", []))
        except (yaml.YAMLError, AttributeError, TypeError, UnicodeDecodeError) as exc:
            raise BagError(f"{meta}: not a rosbag2 metadata file "
                           f"({' '.join(str(exc).split())})") from exc
        cut += [CutSegment(f, _recoverable(f), closed=True)
                for f in sorted(bag.glob("*.mcap")) if f.name not in listed]
    return cut


def _check(path: Path) -> None:
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        cut = cut_segments(path)
        why = ("; " + "; ".join(c.describe() for c in cut)) if cut else ""
        raise BagError(f"{path}: no metadata.yaml: not a rosbag2 bag, or the recorder was "
                       f"killed before closing its first segment{why}")


MCAP_MAGIC = b"\x89MCAP0\r\n"


def _segment_files(path: Path) -> list[Path]:
    """The MCAP files a bag reads: the file itself, or those its metadata.yaml lists."""
    if path.is_file():
        return [path]
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text()) or {}
        names = info["rosbag2_bagfile_information"]["relative_file_paths"]
        return [path / str(n) for n in names]
    except Exception:  # metadata.yaml itself is the problem: rosbags says so
        return sorted(path.glob("*.mcap"))


def diagnose(path: Path) -> str:
    """Which of a bag's segment files is damaged and how ("" when none looks it)."""
    for f in _segment_files(path):
        if not f.is_file():
            return f"{f.name} is missing"
        size = f.stat().st_size
        with f.open("rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
            fh.seek(max(0, size - len(MCAP_MAGIC)))
            tail = fh.read(len(MCAP_MAGIC))
        if size == 0:
            return f"{f.name} is empty"
        if head != MCAP_MAGIC:
            return f"{f.name} is not an MCAP file (no MCAP magic at its start)"
        if tail != MCAP_MAGIC:
            return (f"{f.name} is truncated (no MCAP footer: cut while it was written, "
                    f"{size} bytes)")
    return ""


def _bag_error(path: Path, exc: BaseException) -> BagError:
    why = diagnose(path)
    return BagError(f"{path}: cannot read: {why + ' (' if why else ''}"
                    f"{' '.join(str(exc).split()) or type(exc).__name__}{')' if why else ''}")


class _Reader(AnyReader):
    """AnyReader whose failures (opening, or a damaged chunk met while reading) are a
    BagError naming the bag and, where it can tell, the damaged segment file."""

    def __init__(self, path: Path) -> None:
        super().__init__([path])
        self._bag = path

    def open(self) -> None:
        try:
            super().open()
        except BagError:
            raise
        except Exception as exc:  # rosbags raises several types for a damaged bag
            raise _bag_error(self._bag, exc) from exc

    def messages(self, *args: Any, **kwargs: Any) -> Iterator[tuple[Connection, int, bytes]]:
        try:
            yield from super().messages(*args, **kwargs)
        except BagError:
            raise
        except Exception as exc:
            raise _bag_error(self._bag, exc) from exc


def reader(path: Path | str) -> AnyReader:
    """An (unopened) AnyReader of a bag directory or bare .mcap file; any failure to open or
    read it is a BagError naming the bag (and the damaged segment, if one is)."""
    path = Path(path)
    _check(path)
    return _Reader(path)


def summarize(path: Path | str) -> BagSummary:
    """Topics, types, counts, rates, duration, size of a bag (one pass over its timestamps)."""
    path = Path(path)
    _check(path)
    try:
        with _Reader(path) as bag:
            first: dict[str, int] = {}
            last: dict[str, int] = {}
            for conn, stamp, _ in bag.messages():
                first.setdefault(conn.topic, stamp)
                last[conn.topic] = stamp
            topics = []
            for conn in _unique(bag.connections):
                count = sum(c.msgcount for c in bag.connections if c.topic == conn.topic)
                span = (last.get(conn.topic, 0) - first.get(conn.topic, 0)) / 1e9
                rate = (count - 1) / span if count > 1 and span > 0 else 0.0
                qos = tuple(getattr(conn.ext, "offered_qos_profiles", ()) or ())
                topics.append(TopicSummary(conn.topic, conn.msgtype, count, rate, conn.digest,
                                           qos))
            files = _files(path, bag)
            start, end = (bag.start_time, bag.end_time) if bag.message_count else (0, 0)
    except BagError:
        raise
    except Exception as exc:  # rosbags raises several types for a damaged file
        raise _bag_error(path, exc) from exc
    size = sum(f.stat().st_size for f in files)
    return BagSummary(path, files, size, start, end, topics, cut_segments(path))


def _unique(connections: Sequence[Connection]) -> list[Connection]:
    seen, out = set(), []
    for c in connections:
        if c.topic not in seen:
            seen.add(c.topic)
            out.append(c)
    return out


def _files(path: Path, bag: AnyReader) -> list[Path]:
    if path.is_file():
        return [path]
    return sorted(path.glob("*.mcap"))


def messages(path: Path | str, topics: Sequence[str] = ()) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type, bag timestamp ns, raw CDR bytes) in time order, optionally for `topics`."""
    with reader(path) as bag:
        conns = [c for c in bag.connections if not topics or c.topic in topics]
        for conn, stamp, data in bag.messages(connections=conns):
            yield conn.topic, conn.msgtype, stamp, data
