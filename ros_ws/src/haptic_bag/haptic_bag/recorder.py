"""Which topics a recording takes and what the bag keeps about them (no ROS here).

`TopicFilter` is `ros2 bag record`'s selection: explicit topic names, or every topic (the
default), optionally narrowed by a regex and thinned by exclude regexes. `Recorder` turns a
discovered topic (name, type, the publishers' offered QoS) into a bag topic with its full
message definition and type hash, and writes messages as the raw bytes that arrived.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from datetime import datetime

from haptic_common.interfaces import UnknownType, message_definition
from rosbags.interfaces import Qos

from .bag_writer import SegmentedBagWriter, TopicSpec


def default_bag_name(now: datetime | None = None, prefix: str = "rosbag2") -> str:
    """`rosbag2_YYYY_MM_DD-HH_MM_SS`, ros2 bag's default name."""
    return f"{prefix}_{(now or datetime.now()).strftime('%Y_%m_%d-%H_%M_%S')}"


@dataclass(frozen=True)
class TopicFilter:
    """Topic selection: `topics` (exact names; empty = all), `regex`, `exclude` regexes."""

    topics: tuple[str, ...] = ()
    regex: str = ""
    exclude: tuple[str, ...] = ()
    _compiled: tuple[re.Pattern[str] | None, tuple[re.Pattern[str], ...]] = field(
        init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in self.topics:
            if not name.startswith("/"):
                raise ValueError(f"topic names to record must be absolute, got {name!r}")
        try:
            include = re.compile(self.regex) if self.regex else None
            exclude = tuple(re.compile(x) for x in self.exclude)
        except re.error as exc:
            raise ValueError(f"bad topic regex: {exc}") from None
        object.__setattr__(self, "_compiled", (include, exclude))

    def accepts(self, topic: str) -> bool:
        include, exclude = self._compiled
        if self.topics and topic not in self.topics:
            return False
        if include is not None and not include.search(topic):
            return False
        return not any(x.search(topic) for x in exclude)


@dataclass
class Recorder:
    """A bag being written plus the bookkeeping of which topics it took or refused."""

    writer: SegmentedBagWriter
    selection: TopicFilter = field(default_factory=TopicFilter)
    warn: Callable[[str], None] = print
    refused: dict[str, str] = field(default_factory=dict)  # topic -> why

    def wants(self, topic: str) -> bool:
        """A topic not yet recorded, not refused before, and selected."""
        return (topic not in self.writer.topics and topic not in self.refused
                and self.selection.accepts(topic))

    def add(self, topic: str, types: Sequence[str], offered: Iterable[Qos]) -> TopicSpec | None:
        """Add a discovered topic; None (and a warning, once) if it cannot be recorded."""
        if len(types) != 1:
            return self.refuse(topic, f"{len(types)} types on one topic: {list(types)}")
        try:
            msgdef, rihs01 = message_definition(types[0])
        except UnknownType as exc:
            return self.refuse(topic, str(exc))
        spec = TopicSpec(topic, types[0], msgdef, rihs01, tuple(offered))
        self.writer.add_topic(spec)
        return spec

    def refuse(self, topic: str, why: str) -> None:
        self.refused[topic] = why
        self.warn(f"not recording {topic}: {why}")
        return None

    def missing(self) -> list[str]:
        """Explicitly requested topics never seen (said at the end, not silently dropped)."""
        return [t for t in self.selection.topics
                if t not in self.writer.topics and t not in self.refused]

