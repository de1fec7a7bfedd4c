"""`bag_play BAG`: republish a recorded session with its original timing.

    bag_play out/bags/demo_... [--rate 2] [--start-offset 10] [--loop] [--topics /a /b]
             [--clock 100] [--delay 1] [--ros-args -r /tactile/image:=/replay/tactile]

Each topic is offered with the QoS its recorders saw (reliable / transient local when every
recorded publisher was, so /tf_static and /robot_description latch again). `--clock HZ`
publishes the bag's time on /clock (rosgraph_msgs/Clock) for nodes run with use_sim_time; the
recorded /clock topic is then not replayed (two clocks would fight). `--delay` waits after
creating the publishers so subscribers are discovered before the first message.
Messages are republished as the recorded bytes (never decoded).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import rclpy
from haptic_common.interfaces import UnknownType, message_class
from haptic_common.qos import from_bag_qos
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from .bag_reader import BagError, messages, reader
from .player import Player, PlayOptions

CLOCK_TOPIC = "/clock"


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="bag_play", description=__doc__.split("\n")[0])
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--start-offset", type=float, default=0.0, help="s into the bag")
    parser.add_argument("--loop", action="store_true", help="start over at the end")
    parser.add_argument("--topics", nargs="+", default=[], help="only these topics")
    parser.add_argument("--clock", type=float, default=0.0, metavar="HZ",
                        help="publish the bag time on /clock at HZ (0: off)")
    parser.add_argument("--delay", type=float, default=1.0,
                        help="s to wait for subscribers before playing")
    parser.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                        help="wait up to S s until every topic has a subscriber, then play")
    return parser.parse_args(list(argv))


class PlayNode(Node):
    """Publishers for the bag's topics; the timing is Player's."""

    def __init__(self, topics: dict[str, tuple[str, QoSProfile]], clock: bool) -> None:
        super().__init__("bag_player")
        self.pubs = {}
        for topic, (msgtype, qos) in topics.items():
            self.pubs[topic] = self.create_publisher(message_class(msgtype), topic, qos)
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, 10) if clock else None

    def wait_for_subscribers(self, timeout: float) -> bool:
        """True once every publisher has a matched subscription (False after `timeout` s)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.pubs.values()):
                time.sleep(0.2)  # matched on our side; give the other side a moment too
                return True
            time.sleep(0.05)
        return False

    def publish(self, topic: str, data: bytes) -> None:
        self.pubs[topic].publish(bytes(data))

    def publish_clock(self, stamp_ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.clock_pub.publish(msg)


def bag_topics(path: str, wanted: Sequence[str], clock: bool
               ) -> tuple[dict[str, tuple[str, QoSProfile]], int]:
    """{topic: (type, QoS to offer)} to replay, and the bag's start time."""
    with reader(path) as bag:
        topics: dict[str, tuple[str, QoSProfile]] = {}
        for conn in bag.connections:
            if (wanted and conn.topic not in wanted) or (clock and conn.topic == CLOCK_TOPIC):
                continue
            qos = list(getattr(conn.ext, "offered_qos_profiles", []) or [])
            topics[conn.topic] = (conn.msgtype, from_bag_qos(qos))
        start = bag.start_time if bag.message_count else 0
    missing = [t for t in wanted if t not in topics]
    if missing:
        raise BagError(f"{path}: no topic(s) {', '.join(missing)} in the bag")
    return topics, start


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = parse_args(remove_ros_args(argv)[1:])
    try:
        options = PlayOptions(args.rate, args.start_offset, args.loop, args.clock)
        topics, start = bag_topics(args.bag, args.topics, args.clock > 0)
        for msgtype, _ in topics.values():
            message_class(msgtype)  # fail before anything is published
    except (ValueError, BagError, UnknownType) as exc:
        print(f"bag_play: error: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = PlayNode(topics, clock=args.clock > 0)
    player = None
    rc = 0
    try:
        time.sleep(max(0.0, args.delay))
        if args.wait_subscribers > 0 and not node.wait_for_subscribers(args.wait_subscribers):
            node.get_logger().warning("not every topic has a subscriber; playing anyway")
        player = Player(lambda: ((t, s, d) for t, _, s, d in messages(args.bag, list(topics))),
                        start, node.publish, options, time.monotonic, time.sleep,
                        node.publish_clock if args.clock > 0 else None)
        player.run(stop=lambda: not rclpy.ok())
        time.sleep(0.2)  # let the last messages leave before the publishers go
    except KeyboardInterrupt:
        pass
    except BagError as exc:  # a segment damaged past the part read before playing
        print(f"bag_play: error: {exc}", file=sys.stderr)
        rc = 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    published = player.published if player else 0
    print(f"bag_play: published {published} messages from {args.bag}", flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main())
