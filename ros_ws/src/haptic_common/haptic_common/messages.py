"""numpy <-> ROS message conversions of the haptic-glance stack (one place for the encodings).

Tactile images travel as sensor_msgs/Image, encoding ``32FC1``, 16 x 16, row-major, normalised
pressure in [0, 1]; taxel order as documented in haptic_sim.tactile (image[i, j]: row i runs
from the sensor's +y edge to its -y edge, column j from +x to -x).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Wrench
from sensor_msgs.msg import Image

TACTILE_ENCODING = "32FC1"


def stamp(t: float) -> Time:
    """builtin_interfaces/Time from seconds (sim time is non-negative)."""
    sec, nanosec = divmod(round(t * 1e9), 1_000_000_000)
    return Time(sec=int(sec), nanosec=int(nanosec))


def to_seconds(t: Time) -> float:
    return t.sec + t.nanosec * 1e-9


def image_to_msg(image: np.ndarray, frame_id: str, t: float) -> Image:
    """A float32 pressure image as a 32FC1 Image."""
    img = np.ascontiguousarray(image, dtype=np.float32)
    msg = Image(height=img.shape[0], width=img.shape[1], encoding=TACTILE_ENCODING,
                is_bigendian=0, step=img.shape[1] * 4)
    msg.header.stamp = stamp(t)
    msg.header.frame_id = frame_id
    msg.data = img.tobytes()
    return msg


def msg_to_image(msg: Image) -> np.ndarray:
    """A 32FC1 Image as a float32 array; raises ValueError on any other layout."""
    if msg.encoding != TACTILE_ENCODING or msg.step != msg.width * 4:
        raise ValueError(f"expected a packed {TACTILE_ENCODING} image, got {msg.encoding!r} "
                         f"step {msg.step} width {msg.width}")
    data = np.frombuffer(bytes(msg.data), dtype=np.float32)
    if data.size != msg.height * msg.width:
        raise ValueError(f"image data has {data.size} values, expected {msg.height}x{msg.width}")
    return data.reshape(msg.height, msg.width).copy()


def pose_to_msg(pos: Sequence[float], quat_wxyz: Sequence[float]) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in pos)
    w, x, y, z = (float(v) for v in quat_wxyz)
    p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z = w, x, y, z
    return p


def msg_to_pose(p: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(position, quaternion wxyz)."""
    o = p.orientation
    return (np.array([p.position.x, p.position.y, p.position.z]),
            np.array([o.w, o.x, o.y, o.z]))


def wrench_to_msg(force: Sequence[float], torque: Sequence[float]) -> Wrench:
    w = Wrench()
    w.force.x, w.force.y, w.force.z = (float(v) for v in force)
    w.torque.x, w.torque.y, w.torque.z = (float(v) for v in torque)
    return w
