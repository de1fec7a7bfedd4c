"""The robot as URDF, generated from the one MJCF, for viewers (RViz, Foxglove) and TF.

Nothing here is written by hand: links, joints, limits and visuals come from the compiled
MuJoCo model, so the URDF cannot drift from what the simulator and the controllers use.

- Links: the world body (``world``, with the stand), every body of the robot's subtree
  (``base_body`` of robot.yaml and below: lwr_base, lwr_link_1..7, lwr_flange, ft_sensor,
  myrmex) and the tool site (``myrmex_sensor``) as a link on a fixed joint.
- Joints: each body's hinge becomes a revolute joint of the same name (origin = the body's
  pos/quat in its parent, axis in the body frame, range from the MJCF, effort from the
  joint's motor); a body without joints hangs on a fixed joint ``<parent>_to_<child>``. The
  URDF velocity limit (required by the format; the MJCF has none) is the stack's own bound,
  robot.yaml's ``max_command_step / cycle_time``.
- Visuals: the geoms MuJoCo shows by default (groups 0-2) as URDF primitives; a capsule is a
  cylinder with a sphere at each end (exact). Colours are the geom's material rgba (or its own).
- Inertials: the bodies' masses, centres of mass and principal inertias.

``main`` prints the URDF (``haptic_urdf > robot.urdf``).
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from .kinematics import quat_to_mat
from .robot import RobotConfig, default_robot

VISIBLE_GROUPS = (0, 1, 2)  # MuJoCo's default-visible geom groups; 3 holds the collision geoms
_G = mujoco.mjtGeom


def rpy_to_mat(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def mat_to_rpy(mat: np.ndarray) -> tuple[float, float, float]:
    """Inverse of ``rpy_to_mat``; at pitch = +-pi/2 (gimbal lock) roll is taken as 0."""
    m = np.asarray(mat, dtype=float)
    sp = -m[2, 0]
    if abs(sp) > 1.0 - 1e-12:
        pitch = math.copysign(math.pi / 2, sp)
        return 0.0, pitch, math.atan2(-m[0, 1], m[1, 1])
    return (math.atan2(m[2, 1], m[2, 2]), math.asin(sp), math.atan2(m[1, 0], m[0, 0]))


def _num(values: Sequence[float]) -> str:
    """Space-separated numbers, 12 significant digits; round-off dust (and -0) written as 0."""
    return " ".join(f"{float(v) if abs(v) > 1e-15 else 0.0:.12g}" for v in values)


def _origin(parent: ET.Element, pos: Sequence[float], quat_wxyz: Sequence[float]) -> None:
    ET.SubElement(parent, "origin", xyz=_num(pos), rpy=_num(mat_to_rpy(quat_to_mat(quat_wxyz))))


class _Builder:
    """Walks the compiled model once and emits the URDF elements."""

    def __init__(self, model: mujoco.MjModel, robot: RobotConfig) -> None:
        self.m, self.robot = model, robot
        self.root = ET.Element("robot", name=robot.description_file().stem)
        self.materials: dict[tuple[float, ...], str] = {}
        r = robot.robot
        self.velocity = float(r["max_command_step"]) / float(r["cycle_time"])

    def build(self) -> ET.Element:
        m = self.m
        base = m.body(self.robot.robot["base_body"]).id
        bodies = [0] + [b for b in range(1, m.nbody) if self._under(b, base)]
        for b in bodies:
            self._link(b)
        site = m.site(self.robot.robot["tool_site"])
        ET.SubElement(self.root, "link", name=site.name)
        for b in bodies[1:]:
            self._joint(b)
        self._site_joint(site)
        # Materials first, as the format's readers expect them before use.
        for i, (rgba, name) in enumerate(self.materials.items()):
            mat = ET.Element("material", name=name)
            ET.SubElement(mat, "color", rgba=_num(rgba))
            self.root.insert(i, mat)
        return self.root

    def _under(self, body: int, ancestor: int) -> bool:
        while body not in (0, ancestor):
            body = int(self.m.body_parentid[body])
        return body == ancestor

    def _link(self, b: int) -> None:
        m = self.m
        link = ET.SubElement(self.root, "link", name=m.body(b).name)
        if b != 0 and m.body_mass[b] > 0:
            inertial = ET.SubElement(link, "inertial")
            _origin(inertial, m.body_ipos[b], m.body_iquat[b])
            ET.SubElement(inertial, "mass", value=_num([m.body_mass[b]]))
            ixx, iyy, izz = m.body_inertia[b]
            ET.SubElement(inertial, "inertia", ixx=_num([ixx]), ixy="0", ixz="0",
                          iyy=_num([iyy]), iyz="0", izz=_num([izz]))
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == b and int(m.geom_group[g]) in VISIBLE_GROUPS:
                self._visuals(link, g)

    def _visuals(self, link: ET.Element, g: int) -> None:
        m = self.m
        kind, size, pos, quat = int(m.geom_type[g]), m.geom_size[g], m.geom_pos[g], m.geom_quat[g]
        parts: list[tuple[str, dict[str, str], np.ndarray]] = []
        if kind == _G.mjGEOM_BOX:
            parts.append(("box", {"size": _num(2 * size)}, pos))
        elif kind == _G.mjGEOM_SPHERE:
            parts.append(("sphere", {"radius": _num(size[:1])}, pos))
        elif kind in (_G.mjGEOM_CYLINDER, _G.mjGEOM_CAPSULE):
            parts.append(("cylinder", {"radius": _num(size[:1]), "length": _num([2 * size[1]])},
                          pos))
            if kind == _G.mjGEOM_CAPSULE:
                axis = quat_to_mat(quat)[:, 2] * size[1]
                for end in (pos + axis, pos - axis):
                    parts.append(("sphere", {"radius": _num(size[:1])}, end))
        else:  # planes, meshes, ellipsoids: no geom of the robot description is one
            return
        material = self._material(g)
        for i, (shape, attrs, at) in enumerate(parts):
            name = m.geom(g).name or f"geom_{g}"
            visual = ET.SubElement(link, "visual", name=name if i == 0 else f"{name}_end{i}")
            _origin(visual, at, quat)
            ET.SubElement(ET.SubElement(visual, "geometry"), shape, **attrs)
            ET.SubElement(visual, "material", name=material)

    def _material(self, g: int) -> str:
        m = self.m
        mat = int(m.geom_matid[g])
        rgba = tuple(round(float(v), 6) for v in (m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]))
        if rgba not in self.materials:
            name = m.material(mat).name if mat >= 0 else ""
            self.materials[rgba] = name if name and name not in self.materials.values() \
                else f"rgba_{len(self.materials)}"
        return self.materials[rgba]

    def _joint(self, b: int) -> None:
        m = self.m
        parent, child = m.body(int(m.body_parentid[b])).name, m.body(b).name
        njnt = int(m.body_jntnum[b])
        if njnt == 0:
            joint = ET.SubElement(self.root, "joint", name=f"{parent}_to_{child}", type="fixed")
        else:
            j = int(m.body_jntadr[b])
            if njnt > 1 or int(m.jnt_type[j]) != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"body {child!r}: only one hinge per body maps onto URDF")
            if np.linalg.norm(m.jnt_pos[j]) > 1e-12:
                raise ValueError(f"joint {m.joint(j).name!r}: a hinge off the body origin "
                                 "does not map onto a URDF joint origin")
            joint = ET.SubElement(self.root, "joint", name=m.joint(j).name, type="revolute")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        _origin(joint, m.body_pos[b], m.body_quat[b])
        if njnt:
            ET.SubElement(joint, "axis", xyz=_num(m.jnt_axis[j]))
            lo, hi = m.jnt_range[j]
            ET.SubElement(joint, "limit", lower=_num([lo]), upper=_num([hi]),
                          effort=_num([self._effort(j)]), velocity=_num([self.velocity]))

    def _effort(self, j: int) -> float:
        """Torque limit of the joint's drive: its motor's |ctrlrange| x gear (0: none)."""
        m = self.m
        out = 0.0
        for a in range(m.nu):
            if int(m.actuator_trntype[a]) == mujoco.mjtTrn.mjTRN_JOINT \
                    and int(m.actuator_trnid[a, 0]) == j:
                out = max(out, float(np.abs(m.actuator_ctrlrange[a]).max()
                                     * abs(m.actuator_gear[a, 0])))
        return out

    def _site_joint(self, site) -> None:
        parent = self.m.body(int(site.bodyid[0])).name
        joint = ET.SubElement(self.root, "joint", name=f"{parent}_to_{site.name}", type="fixed")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=site.name)
        _origin(joint, site.pos, site.quat)


def robot_urdf(description: str | Path | None = None, robot: RobotConfig | None = None) -> str:
    """The URDF (XML text) of the robot description (default: robot.yaml's MJCF)."""
    robot = robot or default_robot()
    path = Path(description) if description else robot.description_file()
    model = mujoco.MjModel.from_xml_path(str(path))
    root = _Builder(model, robot).build()
    root.set("name", path.stem)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def main(argv: list[str] | None = None) -> int:
    """Print the URDF of the installed description (or of the MJCF path given)."""
    args = sys.argv[1:] if argv is None else argv
    if args and args[0] in ("-h", "--help"):
        print("usage: haptic_urdf [MJCF]  - print the robot's URDF (default: robot.yaml's)")
        return 0
    sys.stdout.write(robot_urdf(args[0] if args else None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
