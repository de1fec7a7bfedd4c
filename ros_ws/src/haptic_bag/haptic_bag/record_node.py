"""`bag_record`: record the running graph to a rosbag2 bag (v9, MCAP, zstd chunks).

    bag_record -o out/bags/session [TOPIC ...] [--regex R] [--exclude R ...]
               [--segment-seconds 5] [--duration S] [--ros-args ...]

Every topic with a publisher is recorded unless topics or a regex narrow it; new topics are
picked up as they appear (discovery every `--discovery-period` s). Subscriptions are raw
(the CDR bytes are written as they arrived) with rosbag2's QoS adaptation, so best-effort
sensor streams and latched (transient-local) topics are both heard; the publishers' offered
QoS, the message definitions and type hashes go into the bag. SIGINT / SIGTERM close the bag
completely; after SIGKILL every closed segment stays readable (see bag_writer).
The receive time on the system clock (ns since the epoch) is each message's bag timestamp, as
in rosbag2 without use_sim_time; the sim's time is in the messages' headers and on /clock.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Sequence

import rclpy
from haptic_common.interfaces import UnknownType, message_class
from haptic_common.qos import adapted_qos, to_bag_qos
from haptic_common.spinning import events_executor, spin_events
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from .bag_writer import BagExists, SegmentedBagWriter
from .recorder import Recorder, TopicFilter, default_bag_name

ROTATE_CHECK_S = 0.25


class RecordNode(Node):
    """Thin ROS shell: discovery, raw subscriptions, and the clock for the Recorder."""

    def __init__(self, recorder: Recorder, discovery_period: float,
                 duration_s: float = 0.0) -> None:
        super().__init__("bag_recorder")
        self.recorder = recorder
        self.subs = {}
        self._stop_at = time.monotonic() + duration_s if duration_s > 0 else None
        self.done = threading.Event()  # set by SIGINT/SIGTERM or the duration
        self.create_timer(discovery_period, self.discover)
        self.create_timer(ROTATE_CHECK_S, self._tick)
        self.discover()

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if not self.recorder.wants(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: nothing to record yet
            try:
                cls = message_class(types[0]) if len(types) == 1 else None
            except UnknownType as exc:
                self.recorder.refuse(topic, str(exc))
                continue
            offered = [i.qos_profile for i in infos]
            spec = self.recorder.add(topic, types, [to_bag_qos(q) for q in offered])
            if spec is None or cls is None:
                continue
            self.subs[topic] = self.create_subscription(
                cls, topic, self._writer_for(topic), adapted_qos(offered), raw=True)
            self.get_logger().info(f"recording {topic} [{types[0]}]")

    def _writer_for(self, topic: str):
        write = self.recorder.writer.write

        def on_message(data: bytes) -> None:
            write(topic, time.time_ns(), data)  # the system clock, cheaper than a Clock
        return on_message

    def _tick(self) -> None:
        self.recorder.writer.rotate_if_due(time.time_ns())
        if self._stop_at is not None and time.monotonic() >= self._stop_at:
            self.done.set()


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="bag_record", description=__doc__.split("\n")[0])
    parser.add_argument("topics", nargs="*", help="absolute topic names (default: all)")
    parser.add_argument("-o", "--output", default=None,
                        help="bag directory to create (never overwritten); default "
                             "./rosbag2_<date-time>")
    parser.add_argument("--regex", default="", help="record only topics matching this regex")
    parser.add_argument("--exclude", action="append", default=[],
                        help="skip topics matching this regex (repeatable)")
    parser.add_argument("--segment-seconds", type=float, default=5.0,
                        help="close a segment every S s (SIGKILL loses at most that)")
    parser.add_argument("--discovery-period", type=float, default=0.2,
                        help="seconds between topic discoveries")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after S seconds")
    parser.add_argument("--no-compression", action="store_true",
                        help="plain MCAP chunks (default: zstd)")
    args = parser.parse_args(list(argv))
    if args.discovery_period <= 0:
        parser.error("--discovery-period must be > 0")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = parse_args(remove_ros_args(argv)[1:])
    try:
        selection = TopicFilter(tuple(args.topics), args.regex, tuple(args.exclude))
        writer = SegmentedBagWriter(args.output or default_bag_name(), args.segment_seconds,
                                    compress=not args.no_compression,
                                    custom_data={"recorder": "haptic_bag bag_record"})
    except (ValueError, BagExists) as exc:
        print(f"bag_record: error: {exc}", file=sys.stderr)
        return 2
    # Signals only set a flag: a KeyboardInterrupt raised inside a write could leave a segment
    # half-registered; the loop below notices the flag between callbacks and closes the bag.
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        recorder = Recorder(writer, selection)
        node = RecordNode(recorder, args.discovery_period, args.duration)
        recorder.warn = node.get_logger().warning
        node.get_logger().info(f"recording to {writer.path}")
        # rclpy's EventsExecutor: the SingleThreadedExecutor rebuilt its wait set (every
        # subscription and its QoS event handlers) per message, 3x the CPU (measured)
        spin_events(events_executor(node), until=lambda: stop.is_set() or node.done.is_set())
    finally:
        writer.close()
        if node is not None:
            for topic in node.recorder.missing():
                print(f"bag_record: warning: {topic} was requested but never published",
                      file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    print(f"bag_record: wrote {writer.path}: {writer.message_count} messages on "
          f"{len(writer.topics)} topics in {len(writer.closed)} segment(s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
