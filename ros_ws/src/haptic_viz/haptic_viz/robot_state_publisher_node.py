"""`robot_state_publisher`: /tf from the measured joint states, /tf_static and the URDF.

Subscribes `joint_states` (sensor-data QoS) and publishes, per joint state, the movable
joints' transforms on `/tf` (tf2_msgs/TFMessage, stamped with the joint state's stamp). Once at
start: `/tf_static` (the fixed joints, world -> lwr_base, world -> `zone/<name>` for each
exploration zone; transient local) and `robot_description` (std_msgs/String, the URDF
haptic_description generates from the MJCF; transient local, so late viewers get it). The
transforms are plain Python in tf_tree.py; a joint state it refuses (unknown joint, bad
lengths) is logged (throttled) and dropped. `/tf` and `/tf_static` are absolute, as in ROS;
`joint_states` and `robot_description` follow remaps and namespaces.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from haptic_common.spinning import run_node
from haptic_common.zones import ZoneConfig
from haptic_description.urdf import robot_urdf
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from .tf_tree import TfTree, Transform

# Parameters and their defaults; config/robot_state_publisher.yaml restates them (a test keeps
# the two equal).
DEFAULTS: dict[str, Any] = {
    "description_file": "",      # MJCF; empty: robot.yaml's (haptic_description)
    "zones_file": "",            # empty: haptic_common's config/zones.yaml
    "zone_frame_prefix": "zone/",  # zone frames are <prefix><zone name>
}
FRAME_PREFIX = re.compile(r"^(?:[A-Za-z_][A-Za-z0-9_]*/?)*$")
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # as tf2's broadcaster


@dataclass(frozen=True)
class RspParams:
    """Checked parameters (see DEFAULTS)."""

    description_file: str
    zones_file: str
    zone_frame_prefix: str

    @classmethod
    def from_dict(cls, p: Mapping[str, Any]) -> RspParams:
        unknown = set(p) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown parameters {sorted(unknown)}")
        out = cls(**{k: p.get(k, v) for k, v in DEFAULTS.items()})
        for name in DEFAULTS:
            if not isinstance(getattr(out, name), str):
                raise ValueError(f"{name} must be a string, got {getattr(out, name)!r}")
        for name in ("description_file", "zones_file"):
            path = getattr(out, name)
            if path and not Path(path).is_file():
                raise ValueError(f"{name}: no such file {path!r}")
        if not FRAME_PREFIX.match(out.zone_frame_prefix):
            raise ValueError(f"zone_frame_prefix {out.zone_frame_prefix!r} is no frame prefix "
                             "(letters, digits, _ and /, not starting with / or a digit)")
        return out


def transform_msgs(transforms: Iterable[Transform], stamp: Time) -> TFMessage:
    """One TFMessage of the core's transforms, all with `stamp`."""
    msg = TFMessage()
    for t in transforms:
        ts = TransformStamped()
        ts.header.stamp = stamp
        ts.header.frame_id, ts.child_frame_id = t.parent, t.child
        tr, rot = ts.transform.translation, ts.transform.rotation
        tr.x, tr.y, tr.z = t.xyz
        rot.x, rot.y, rot.z, rot.w = t.quat
        msg.transforms.append(ts)
    return msg


class RobotStatePublisherNode(Node):
    """Thin ROS shell around TfTree."""

    def __init__(self) -> None:
        super().__init__("robot_state_publisher")
        p = RspParams.from_dict({k: self.declare_parameter(k, v).value
                                 for k, v in DEFAULTS.items()})
        self.urdf = robot_urdf(p.description_file or None)
        zones = ZoneConfig.load(p.zones_file or None).zones
        self.tree = TfTree(self.urdf, zones, p.zone_frame_prefix)
        self.rejected = 0
        self.pub_tf = self.create_publisher(TFMessage, "/tf", TF_QOS)
        self.pub_static = self.create_publisher(TFMessage, "/tf_static", LATCHED)
        self.pub_description = self.create_publisher(String, "robot_description", LATCHED)
        self.sub = self.create_subscription(JointState, "joint_states", self._on_joints,
                                            qos_profile_sensor_data)
        self.pub_description.publish(String(data=self.urdf))
        static = self.tree.static_transforms()
        self.pub_static.publish(transform_msgs(static, self.get_clock().now().to_msg()))
        self.get_logger().info(
            f"{self.sub.topic_name} -> /tf ({len(self.tree.joint_names)} joints); /tf_static: "
            f"{len(static)} frames ({len(zones)} zones as {p.zone_frame_prefix}<name>); "
            f"{self.pub_description.topic_name}: {len(self.urdf)} characters of URDF")

    def _on_joints(self, msg: JointState) -> None:
        try:
            self.tree.update(msg.name, msg.position)
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().error(f"dropped a joint state on {self.sub.topic_name} "
                                    f"({self.rejected} so far): {exc}",
                                    throttle_duration_sec=1.0)
            return
        self.pub_tf.publish(transform_msgs(self.tree.movable_transforms(), msg.header.stamp))


def main(args: list[str] | None = None) -> int:
    return run_node(RobotStatePublisherNode, "robot_state_publisher", args)


if __name__ == "__main__":
    sys.exit(main())
