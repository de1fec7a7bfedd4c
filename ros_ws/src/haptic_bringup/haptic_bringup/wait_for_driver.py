"""`wait_for_driver`: wait for an external driver's contract topics; exit 1 naming a silent one.

Started in place of the driver by `haptic_launch GRAPH --driver external` (and by
graphs/robot.yaml): it subscribes to joint_states, ft_sensor/wrench and tactile/image (with the
graph's remaps) and waits for a subscriber on joint_impedance_command. All there: it says so
and exits 0 (the rest of the graph runs on). Not within `timeout` s: it prints which names got
nothing and exits 1, so the launcher stops the graph with that message.
"""

from __future__ import annotations

import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import JointImpedanceCommand
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = Node("wait_for_driver")
    timeout = float(node.declare_parameter("timeout", 30.0).value)
    seen: dict[str, bool] = {}
    names: dict[str, str] = {}  # contract name -> resolved (remapped) name
    for topic, typ in (("joint_states", JointState), ("ft_sensor/wrench", WrenchStamped),
                       ("tactile/image", Image)):
        sub = node.create_subscription(typ, topic, lambda _m, t=topic: seen.__setitem__(t, True),
                                       qos_profile_sensor_data)
        seen[topic], names[topic] = False, sub.topic_name
    probe = node.create_publisher(JointImpedanceCommand, "joint_impedance_command", 10)
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            if all(seen.values()) and probe.get_subscription_count() > 0:
                node.get_logger().info(f"driver ready: data on {sorted(names.values())}, "
                                       f"commands taken on '{probe.topic_name}'")
                return 0
            rclpy.spin_once(node, timeout_sec=0.05)
        missing = [f"no data on '{names[t]}'" for t, ok in seen.items() if not ok]
        if probe.get_subscription_count() == 0:
            missing.append(f"nobody takes commands on '{probe.topic_name}'")
        print(f"wait_for_driver: after {timeout:g} s: {'; '.join(missing)}: is the driver "
              "running, in this ROS domain, with its topics remapped to these names?",
              file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
