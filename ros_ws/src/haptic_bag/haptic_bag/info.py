"""`bag_info BAG`: what a bag holds (the `ros2 bag info` view, plus cut segments).

    bag_info out/bags/demo_2026_12_14-22_30_00      # a bag directory
    bag_info some_segment.mcap                      # a bare MCAP file
    bag_info BAG --qos                              # also each topic's offered QoS

Exit status 0 for a complete bag, 1 when a segment is cut (a killed recorder; the complete
segments are listed and readable), 2 when the path is not a readable bag.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from datetime import UTC, datetime

from rosbags.rosbag2.metadata import dump_qos_v9

from .bag_reader import BagError, BagSummary, summarize


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _time(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def format_summary(s: BagSummary, qos: bool = False) -> str:
    width = max((len(t.name) for t in s.topics), default=5)
    type_width = max((len(t.msgtype) for t in s.topics), default=4)
    lines = [
        f"Bag:          {s.path}",
        f"Files:        {len(s.files)} ({', '.join(f.name for f in s.files[:3])}"
        f"{', ...' if len(s.files) > 3 else ''})",
        f"Size:         {_size(s.size_bytes)}",
        f"Duration:     {s.duration_s:.3f} s",
        f"Start:        {_time(s.start_ns) if s.start_ns else '-'}",
        f"End:          {_time(s.end_ns) if s.end_ns else '-'}",
        f"Messages:     {s.message_count}",
        f"Topics:       {len(s.topics)}",
    ]
    for t in s.topics:
        lines.append(f"  {t.name:<{width}}  {t.msgtype:<{type_width}}  {t.count:>8}  "
                     f"{t.rate_hz:8.1f} Hz")
        if qos:
            for q in dump_qos_v9(list(t.qos)):
                lines.append(f"      qos: {q['reliability']}, {q['durability']}, "
                             f"{q['history']} {q['depth']}")
    for c in s.cut:
        lines.append(f"WARNING: {c.describe()}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bag_info", description=__doc__.split("\n")[0])
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--qos", action="store_true", help="print each topic's offered QoS")
    args = parser.parse_args(argv)
    try:
        summary = summarize(args.bag)
    except BagError as exc:
        print(f"bag_info: error: {exc}", file=sys.stderr)
        return 2
    print(format_summary(summary, qos=args.qos))
    return 1 if summary.cut else 0


if __name__ == "__main__":
    sys.exit(main())
