"""A rosbag2 (version 9, MCAP, zstd chunks) writer that rotates segments, on `rosbags`.

Why segments: rosbags writes an MCAP file's footer and the bag's metadata.yaml only on close,
so a writer killed with SIGKILL would leave nothing readable. Here each segment is a complete
rosbags bag written into `<bag>/<name>_<k>/`; when it is closed its .mcap moves up to
`<bag>/<name>_<k>.mcap` (rosbag2's own file naming) and `<bag>/metadata.yaml` is rewritten
(atomically) to list every closed segment. A kill loses only the open segment (at most
`segment_s` of data), and `bag_reader` names it as cut. Messages are written as received:
CDR bytes from raw subscriptions, never decoded. A bag is never overwritten.
"""

from __future__ import annotations

import os
import shutil
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.metadata import dump_qos_v9

VERSION = 9
STORAGE = "mcap"
ACTIVE_SUFFIX = ".active"  # the directory of the segment being written


class BagExists(FileExistsError):
    """The output path exists: bags are never overwritten or appended to."""


@dataclass(frozen=True)
class TopicSpec:
    """What a bag stores about a topic besides its messages."""

    name: str
    msgtype: str
    msgdef: str          # concatenated ros2msg definition, nested types included
    rihs01: str          # type description hash, "RIHS01_<hex>"
    qos: tuple[Qos, ...]  # offered QoS of every publisher seen


@dataclass
class _Segment:
    index: int
    writer: Writer
    start_ns: int
    connections: dict[str, Connection] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    first_ns: int = 2**63 - 1
    last_ns: int = 0


@dataclass(frozen=True)
class SegmentSummary:
    """A closed segment: its file and what is in it."""

    path: str
    first_ns: int
    last_ns: int
    counts: Mapping[str, int]

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


class SegmentedBagWriter:
    """Writes one bag directory as a sequence of complete, closed MCAP segments."""

    def __init__(self, path: Path | str, segment_s: float = 5.0, compress: bool = True,
                 custom_data: Mapping[str, str] | None = None) -> None:
        if segment_s <= 0:
            raise ValueError(f"segment_s must be > 0, got {segment_s}")
        self.path = Path(path)
        if self.path.exists():
            raise BagExists(f"{self.path} exists already; bags are never overwritten")
        self.path.mkdir(parents=True)
        self.name = self.path.name
        self.segment_ns = int(segment_s * 1e9)
        self.compress = compress
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, TopicSpec] = {}
        self.closed: list[SegmentSummary] = []
        self._segment: _Segment | None = None
        self._closed = False

    # -- topics and messages ----------------------------------------------------------------
    def add_topic(self, spec: TopicSpec) -> None:
        """Register a topic (before its first message); later segments carry it too."""
        if spec.name in self.topics:
            raise ValueError(f"topic {spec.name} is already in the bag")
        self.topics[spec.name] = spec
        if self._segment is not None:
            self._connect(self._segment, spec)

    def write(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message, received at `stamp_ns` (ns since the epoch)."""
        if self._closed:
            raise RuntimeError("bag is closed")
        if topic not in self.topics:
            raise KeyError(f"topic {topic} was not added")
        self.rotate_if_due(stamp_ns)
        seg = self._segment or self._open(stamp_ns)
        seg.writer.write(seg.connections[topic], stamp_ns, data)
        seg.counts[topic] += 1
        seg.first_ns = min(seg.first_ns, stamp_ns)
        seg.last_ns = max(seg.last_ns, stamp_ns)

    def rotate_if_due(self, now_ns: int) -> None:
        """Close the open segment once it spans `segment_s` (called per write and by a timer,
        so a quiet graph still closes its segments)."""
        if self._segment is not None and now_ns - self._segment.start_ns >= self.segment_ns:
            self._close_segment()

    def close(self) -> None:
        """Close the open segment and write the final metadata (idempotent)."""
        if self._closed:
            return
        self._close_segment()
        if not self.closed:  # nothing was recorded: still a valid, empty bag
            self._open(0)
            self._close_segment()
        self._closed = True

    @property
    def message_count(self) -> int:
        open_count = sum(self._segment.counts.values()) if self._segment else 0
        return sum(s.message_count for s in self.closed) + open_count

    # -- segments ---------------------------------------------------------------------------
    def _segment_name(self, index: int) -> str:
        return f"{self.name}_{index}"

    def _open(self, start_ns: int) -> _Segment:
        index = len(self.closed)
        writer = Writer(self.path / (self._segment_name(index) + ACTIVE_SUFFIX), version=VERSION,
                        storage_plugin=StoragePlugin.MCAP)
        if self.compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in self.custom_data.items():
            writer.set_custom_data(key, value)
        writer.open()
        seg = _Segment(index=index, writer=writer, start_ns=start_ns)
        for spec in self.topics.values():
            self._connect(seg, spec)
        self._segment = seg
        return seg

    @staticmethod
    def _connect(seg: _Segment, spec: TopicSpec) -> None:
        seg.connections[spec.name] = seg.writer.add_connection(
            spec.name, spec.msgtype, msgdef=spec.msgdef, rihs01=spec.rihs01,
            offered_qos_profiles=list(spec.qos))

    def _close_segment(self) -> None:
        seg, self._segment = self._segment, None
        if seg is None:
            return
        seg.writer.close()
        active = seg.writer.path
        final = self.path / f"{self._segment_name(seg.index)}.mcap"
        os.replace(active / f"{active.name}.mcap", final)
        shutil.rmtree(active)
        first = seg.first_ns if seg.counts else seg.start_ns
        self.closed.append(SegmentSummary(final.name, first, max(seg.last_ns, first),
                                          dict(seg.counts)))
        self._write_metadata()

    # -- metadata.yaml ----------------------------------------------------------------------
    def metadata(self) -> dict:
        """rosbag2 v9 metadata of the closed segments (the layout rosbags and ros2 bag read)."""
        segs = self.closed
        start = min((s.first_ns for s in segs), default=0)
        end = max((s.last_ns for s in segs), default=0)
        totals: dict[str, int] = defaultdict(int)
        for s in segs:
            for topic, n in s.counts.items():
                totals[topic] += n
        return {"rosbag2_bagfile_information": {
            "version": VERSION,
            "storage_identifier": STORAGE,
            "relative_file_paths": [s.path for s in segs],
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(totals.values()),
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": dump_qos_v9(list(t.qos)),
                    "type_description_hash": t.rihs01,
                }, "message_count": totals.get(t.name, 0)}
                for t in self.topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {"path": s.path,
                 "starting_time": {"nanoseconds_since_epoch": s.first_ns},
                 "duration": {"nanoseconds": s.last_ns - s.first_ns},
                 "message_count": s.message_count}
                for s in segs
            ],
            "custom_data": self.custom_data or None,
            "ros_distro": "jazzy",
        }}

    def _write_metadata(self) -> None:
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump(self.metadata(), sort_keys=False), "utf8")
        os.replace(tmp, self.path / "metadata.yaml")

