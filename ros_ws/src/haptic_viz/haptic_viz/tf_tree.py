"""The robot_state_publisher's job without ROS or a clock: URDF + joint positions -> transforms.

Reads the URDF (the one ``haptic_description.urdf`` generates from the MJCF, or any URDF with
revolute / continuous / prismatic / fixed joints) and answers two questions:

- ``static_transforms()``: every fixed joint (world -> lwr_base, flange -> ft_sensor, ...) and
  each exploration zone frame (``<zone_prefix><name>``, e.g. ``zone/zone_1``, child of the
  URDF's root link, the world), for /tf_static;
- ``movable_transforms()``: one transform per movable joint, parent link -> child link, at the
  joint's last known position, for /tf.

``update(names, positions)`` takes a joint state. A name the URDF does not move raises
ValueError (and nothing is changed), so a driver publishing another robot's joints is noticed.
A movable joint missing from a message keeps its last value (drivers may split joints over
several messages, as ROS's robot_state_publisher allows); a joint never received has no
transform yet, so its child frames are absent rather than drawn at a made-up pose.

Quaternions are (x, y, z, w), as in geometry_msgs.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from haptic_common.zones import Zone, mat_to_quat
from haptic_description.urdf import rpy_to_mat

MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class Transform:
    """parent <- child: the child frame's origin and axes in the parent frame."""

    parent: str
    child: str
    xyz: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # x, y, z, w


@dataclass(frozen=True)
class Joint:
    """One URDF joint: origin (parent link <- joint frame), axis in the joint frame."""

    name: str
    type: str
    parent: str
    child: str
    xyz: np.ndarray
    rotation: np.ndarray  # 3x3
    axis: np.ndarray

    def transform(self, position: float = 0.0) -> Transform:
        """parent <- child at ``position`` (rad or m; ignored for a fixed joint)."""
        rot, xyz = self.rotation, self.xyz
        if self.type == "prismatic":
            xyz = xyz + rot @ (self.axis * position)
        elif self.type != "fixed":
            rot = rot @ _axis_angle(self.axis, position)
        return Transform(self.parent, self.child, _vec(xyz), mat_to_quat_xyzw(rot))


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: rotation by ``angle`` about the unit vector ``axis``."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def mat_to_quat_xyzw(m: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (geometry_msgs order)."""
    w, x, y, z = mat_to_quat(m)
    return (float(x), float(y), float(z), float(w))


def _floats(el: ET.Element | None, attr: str, default: str) -> np.ndarray:
    text = el.get(attr, default) if el is not None else default
    out = np.array([float(v) for v in text.split()])
    if out.shape != (3,) or not np.all(np.isfinite(out)):
        raise ValueError(f"{attr}={text!r}: expected three finite numbers")
    return out


def parse_urdf(urdf: str) -> tuple[str, list[Joint]]:
    """(root link, joints) of a URDF; ValueError for what a TF tree cannot hold."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ValueError(f"URDF does not parse: {exc}") from exc
    links = [link.get("name", "") for link in root.findall("link")]
    joints = []
    for j in root.findall("joint"):
        name, kind = j.get("name", ""), j.get("type", "")
        parent, child = j.find("parent"), j.find("child")
        if kind not in (*MOVABLE, "fixed"):
            raise ValueError(f"joint {name!r}: type {kind!r} is not supported")
        if parent is None or child is None:
            raise ValueError(f"joint {name!r} needs a parent and a child link")
        try:
            origin = j.find("origin")
            axis = _floats(j.find("axis"), "xyz", "1 0 0")
            joints.append(Joint(name, kind, parent.get("link", ""), child.get("link", ""),
                                _floats(origin, "xyz", "0 0 0"),
                                rpy_to_mat(_floats(origin, "rpy", "0 0 0")),
                                axis / np.linalg.norm(axis)))
        except ValueError as exc:
            raise ValueError(f"joint {name!r}: {exc}") from exc
    children = [j.child for j in joints]
    roots = [link for link in links if link not in children]
    if len(roots) != 1 or len(set(children)) != len(children):
        raise ValueError(f"URDF links must form one tree, got roots {roots}")
    return roots[0], joints


class TfTree:
    """Fixed and movable transforms of one robot (+ the zones' frames)."""

    def __init__(self, urdf: str, zones: Mapping[str, Zone] | None = None,
                 zone_prefix: str = "zone/") -> None:
        self.root, joints = parse_urdf(urdf)
        self.fixed = [j for j in joints if j.type == "fixed"]
        self.movable = {j.name: j for j in joints if j.type in MOVABLE}
        self.zones = dict(zones or {})
        self.zone_prefix = zone_prefix
        self.positions: dict[str, float] = {}

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.movable)

    def static_transforms(self) -> list[Transform]:
        out = [j.transform() for j in self.fixed]
        for name, zone in self.zones.items():
            half = 0.5 * zone.yaw
            out.append(Transform(self.root, f"{self.zone_prefix}{name}", _vec(zone.origin),
                                 (0.0, 0.0, math.sin(half), math.cos(half))))
        return out

    def update(self, names: Sequence[str], positions: Sequence[float]) -> None:
        """Take one joint state; ValueError (nothing changed) for unknown names, a length
        mismatch or a non-finite position."""
        names = list(names)
        if len(names) != len(positions):
            raise ValueError(f"{len(names)} joint names but {len(positions)} positions")
        unknown = [n for n in names if n not in self.movable]
        if unknown:
            raise ValueError(f"unknown joints {unknown}; the URDF moves {list(self.movable)}")
        values = [float(p) for p in positions]
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"joint positions must be finite, got {values}")
        self.positions.update(zip(names, values, strict=True))

    def movable_transforms(self) -> list[Transform]:
        """The movable joints' transforms at their last positions (joints never received:
        none)."""
        return [j.transform(self.positions[n]) for n, j in self.movable.items()
                if n in self.positions]
