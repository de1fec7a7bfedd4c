"""`tactile_viz`: `tactile/image` as `tactile/image_mono8` and `tactile/markers` for viewers.

Subscribes `tactile/image` (the contract's 32FC1 pressure image, sensor-data QoS) and publishes
`tactile/image_mono8` (sensor_msgs/Image `mono8`, enlarged `upscale` times) and
`tactile/markers` (visualization_msgs/MarkerArray: one CUBE_LIST in the image's frame, a cube
per taxel on the pad), both with the input's stamp and frame. The views are plain Python in
tactile_views.py. Outputs are reliable depth 1, so RViz's and Foxglove's default
subscriptions match; `max_rate` (wall clock: viewers are people) thins them, since a sim
running faster than real time would otherwise flood a viewer. A bad image (size, encoding,
values) is logged (throttled) and nothing is published.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from geometry_msgs.msg import Point
from haptic_common.messages import msg_to_image
from haptic_common.spinning import run_node
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .tactile_views import PadGeometry, check_image, cube_list, to_mono8

# Parameters and their defaults; config/tactile_viz.yaml restates them (a test keeps the two
# equal).
DEFAULTS: dict[str, Any] = {
    "rows": 16,                  # taxels of the contract's image (docs/driver_contract.md, C3)
    "cols": 16,
    "upscale": 8,                # pixels per taxel side in tactile/image_mono8 (nearest)
    "marker_max_height": 0.02,   # m: a cube at pressure 1 stands this far out of the face
    "max_rate": 30.0,            # Hz wall: at most this many outputs per second; 0 = all
}
MARKER_NS = "tactile"
VIEW_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class TactileVizParams:
    """Checked parameters (see DEFAULTS)."""

    rows: int
    cols: int
    upscale: int
    marker_max_height: float
    max_rate: float

    @classmethod
    def from_dict(cls, p: Mapping[str, Any]) -> TactileVizParams:
        unknown = set(p) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown parameters {sorted(unknown)}")
        out = cls(**{k: p.get(k, v) for k, v in DEFAULTS.items()})
        for name in ("rows", "cols", "upscale"):
            v = getattr(out, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 1024:
                raise ValueError(f"{name} must be an integer in [1, 1024], got {v!r}")
        for name in ("marker_max_height", "max_rate"):
            v = getattr(out, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < 1e6:
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        return out


class TactileVizNode(Node):
    """Thin ROS shell around tactile_views."""

    def __init__(self) -> None:
        super().__init__("tactile_viz")
        self.p = TactileVizParams.from_dict({k: self.declare_parameter(k, v).value
                                             for k, v in DEFAULTS.items()})
        self.pad = PadGeometry.from_description()
        self.rejected = 0
        self.last_out = -float("inf")
        self.pub_mono = self.create_publisher(Image, "tactile/image_mono8", VIEW_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, "tactile/markers", VIEW_QOS)
        self.sub = self.create_subscription(Image, "tactile/image", self._on_image,
                                            qos_profile_sensor_data)
        p = self.p
        self.get_logger().info(
            f"{self.sub.topic_name} ({p.rows}x{p.cols}) -> {self.pub_mono.topic_name} (x"
            f"{p.upscale}), {self.pub_markers.topic_name} (pad {self.pad.size_x * 1e3:g} x "
            f"{self.pad.size_y * 1e3:g} mm); at most {p.max_rate or 'every'} Hz")

    def _on_image(self, msg: Image) -> None:
        now = time.monotonic()
        if self.p.max_rate and now - self.last_out < 1.0 / self.p.max_rate:
            return
        try:
            image = check_image(msg_to_image(msg), self.p.rows, self.p.cols)
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warning(f"dropped an image on {self.sub.topic_name} "
                                      f"({self.rejected} so far): {exc}",
                                      throttle_duration_sec=1.0)
            return
        self.last_out = now
        self.pub_mono.publish(self._mono(image, msg))
        self.pub_markers.publish(MarkerArray(markers=[self._cubes(image, msg)]))

    def _mono(self, image, msg: Image) -> Image:
        grey = to_mono8(image, self.p.upscale)
        out = Image(height=grey.shape[0], width=grey.shape[1], encoding="mono8",
                    is_bigendian=0, step=grey.shape[1])
        out.header = msg.header
        out.data = grey.tobytes()
        return out

    def _cubes(self, image, msg: Image) -> Marker:
        cubes = cube_list(image, self.pad, self.p.marker_max_height)
        m = Marker(ns=MARKER_NS, id=0, type=Marker.CUBE_LIST, action=Marker.ADD,
                   frame_locked=True)
        m.header = msg.header
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = cubes.scale
        m.points = [Point(x=x, y=y, z=z) for x, y, z in cubes.points.tolist()]
        m.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in cubes.colours.tolist()]
        m.color.a = 1.0
        return m


def main(args: list[str] | None = None) -> int:
    return run_node(TactileVizNode, "tactile_viz", args)


if __name__ == "__main__":
    sys.exit(main())
