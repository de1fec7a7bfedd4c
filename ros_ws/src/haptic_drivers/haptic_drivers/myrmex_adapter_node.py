"""`myrmex_adapter`: the Myrmex driver's raw frames as the contract's `tactile/image`.

Subscribes `myrmex/raw` (sensor_msgs/Image, `mono16`, 16 x 16 ADC counts) and publishes
`tactile/image` (sensor_msgs/Image `32FC1`, normalised pressure, frame `tactile_frame`) with the
input's stamp, both with sensor-data QoS: a late frame is worth less than the next one. The
conversion and taxel order are plain Python in myrmex_adapter.py. A frame that fails a check is
logged (throttled) and dropped, never published half-converted.
"""

from __future__ import annotations

import sys

import numpy as np
from haptic_common.messages import image_to_msg
from haptic_common.spinning import run_node
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from .myrmex_adapter import DEFAULTS, MyrmexAdapter, MyrmexParams

RAW_ENCODING = "mono16"


def raw_from_msg(msg: Image, rows: int, cols: int) -> np.ndarray:
    """The counts of a packed `mono16` Image, shape (rows, cols); ValueError on any other layout."""
    if msg.encoding != RAW_ENCODING:
        raise ValueError(f"expected encoding {RAW_ENCODING!r}, got {msg.encoding!r}")
    if (msg.height, msg.width) != (rows, cols):
        raise ValueError(f"expected a {rows}x{cols} image, got {msg.height}x{msg.width}")
    if msg.step != msg.width * 2:
        raise ValueError(f"expected a packed image (step {msg.width * 2}), got step {msg.step}")
    data = bytes(msg.data)
    if len(data) != msg.step * msg.height:
        raise ValueError(f"image data has {len(data)} bytes, expected {msg.step * msg.height}")
    dtype = np.dtype(">u2" if msg.is_bigendian else "<u2")
    return np.frombuffer(data, dtype=dtype).reshape(rows, cols)


class MyrmexAdapterNode(Node):
    """Thin ROS shell around MyrmexAdapter."""

    def __init__(self) -> None:
        super().__init__("myrmex_adapter")
        params = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        self.frame_id = str(self.declare_parameter("tactile_frame", "myrmex_sensor").value)
        self.adapter = MyrmexAdapter(MyrmexParams.from_dict(params))
        self.rejected = 0
        self.pub = self.create_publisher(Image, "tactile/image", qos_profile_sensor_data)
        self.sub = self.create_subscription(Image, "myrmex/raw", self._on_raw,
                                            qos_profile_sensor_data)
        p = self.adapter.params
        self.get_logger().info(
            f"{self.sub.topic_name} -> {self.pub.topic_name} (frame {self.frame_id}): "
            f"{p.rows}x{p.cols}, full scale {p.full_scale}, inverted {p.inverted}, rotate "
            f"{p.rotate}, flip rows {p.flip_rows} cols {p.flip_cols}, zero below "
            f"{p.zero_threshold:g}")

    def _on_raw(self, msg: Image) -> None:
        p = self.adapter.params
        try:
            image = self.adapter.convert(raw_from_msg(msg, p.rows, p.cols))
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().error(f"dropped a frame on {self.sub.topic_name} "
                                    f"({self.rejected} so far): {exc}",
                                    throttle_duration_sec=1.0)
            return
        out = image_to_msg(image, self.frame_id, 0.0)
        out.header.stamp = msg.header.stamp  # exact: a float round trip loses ~100 ns at epoch
        self.pub.publish(out)


def main(args: list[str] | None = None) -> int:
    return run_node(MyrmexAdapterNode, "myrmex_adapter", args)


if __name__ == "__main__":
    sys.exit(main())
