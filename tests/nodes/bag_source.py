"""Test publisher for the recorder: known messages on topics of every QoS kind the graph uses.

Publishes, once every topic has a subscriber: one latched std_msgs/String on `latched`
(reliable, transient local), then `--count` JointState messages on `joints` (sensor-data QoS,
best effort) and as many haptic_msgs/GlanceState on `states` (reliable), at `--rate` Hz,
content numbered so a reader can check every one. `--count 0` streams until stopped. Prints
`PUBLISHED <n>` when done and stays up until SIGINT (so latched data stays available).
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from haptic_msgs.msg import GlanceState
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import String

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--rate", type=float, default=200.0)
    args = parser.parse_args(remove_ros_args(sys.argv)[1:])
    rclpy.init()
    node = rclpy.create_node("bag_source")
    pubs = {
        "latched": node.create_publisher(String, "latched", LATCHED),
        "joints": node.create_publisher(JointState, "joints", qos_profile_sensor_data),
        "states": node.create_publisher(GlanceState, "states", 10),
    }
    try:
        while not all(p.get_subscription_count() > 0 for p in pubs.values()):
            time.sleep(0.05)
        time.sleep(0.5)  # matched here; let the subscriber's side match too
        pubs["latched"].publish(String(data="latched hello"))
        i = 0
        while args.count == 0 or i < args.count:
            pubs["joints"].publish(JointState(name=["j1", "j2"], position=[float(i), -float(i)]))
            pubs["states"].publish(GlanceState(glance_id=i, zone="zone_1", x=i / 1000.0,
                                               message=f"state {i}"))
            i += 1
            time.sleep(1.0 / args.rate)
        print(f"PUBLISHED {i}", flush=True)
        while rclpy.ok():
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
