"""The generated URDF is the MJCF: same joints and limits, and its joint chain composes to the
same tool pose as the MuJoCo kinematics (no ROS needed)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from haptic_description.kinematics import Kinematics, quat_to_mat
from haptic_description.robot import default_robot
from haptic_description.urdf import main, mat_to_rpy, robot_urdf, rpy_to_mat

ROBOT = default_robot()
FRAMES = ["world", "lwr_base", *(f"lwr_link_{i}" for i in range(1, 8)), "lwr_flange",
          "ft_sensor", "myrmex", "myrmex_sensor"]


@pytest.fixture(scope="module")
def urdf() -> ET.Element:
    return ET.fromstring(robot_urdf())


def floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def urdf_fk(root: ET.Element, q: dict[str, float], tip: str) -> np.ndarray:
    """4x4 world <- tip, composed from the URDF's joint origins and axes (written here, from
    the URDF spec, independently of the package's own parser)."""
    by_child = {j.find("child").get("link"): j for j in root.iter("joint")}
    chain = []
    link = tip
    while link in by_child:
        chain.append(by_child[link])
        link = by_child[link].find("parent").get("link")
    assert link == "world"
    t = np.eye(4)
    for joint in reversed(chain):
        origin = joint.find("origin")
        step = np.eye(4)
        step[:3, :3] = rpy_to_mat(floats(origin.get("rpy")))
        step[:3, 3] = floats(origin.get("xyz"))
        t = t @ step
        if joint.get("type") == "revolute":
            axis = floats(joint.find("axis").get("xyz"))
            rot = np.zeros(9)
            quat = np.zeros(4)
            mujoco.mju_axisAngle2Quat(quat, axis, q[joint.get("name")])
            mujoco.mju_quat2Mat(rot, quat)
            spin = np.eye(4)
            spin[:3, :3] = rot.reshape(3, 3)
            t = t @ spin
    return t


def test_links_and_joints_are_the_frames_and_joints_of_the_description(urdf) -> None:
    assert [link.get("name") for link in urdf.iter("link")] == FRAMES
    revolute = [j for j in urdf.iter("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in revolute] == list(ROBOT.joints)
    assert {j.get("type") for j in urdf.iter("joint")} == {"revolute", "fixed"}
    model = mujoco.MjModel.from_xml_path(str(ROBOT.description_file()))
    for j in revolute:
        limit = j.find("limit")
        lo, hi = model.joint(j.get("name")).range
        assert float(limit.get("lower")) == pytest.approx(lo, abs=1e-12)
        assert float(limit.get("upper")) == pytest.approx(hi, abs=1e-12)
        assert float(limit.get("effort")) > 0 and float(limit.get("velocity")) > 0
        np.testing.assert_allclose(floats(j.find("axis").get("xyz")), [0, 0, 1])


def test_visuals_are_primitives_with_defined_colours(urdf) -> None:
    materials = {m.get("name"): floats(m.find("color").get("rgba"))
                 for m in urdf.findall("material")}
    shapes = set()
    for visual in urdf.iter("visual"):
        (geom,) = list(visual.find("geometry"))
        shapes.add(geom.tag)
        assert visual.find("material").get("name") in materials
    assert shapes == {"box", "cylinder", "sphere"}  # capsules: cylinder + two spheres
    assert materials["lwr_orange"] == pytest.approx([0.96, 0.47, 0.06, 1.0])
    pad = [v for v in urdf.iter("visual") if v.get("name") == "myrmex_pad"]
    assert len(pad) == 1
    assert floats(pad[0].find("geometry/box").get("size")) == pytest.approx([0.08, 0.08, 0.006])


@pytest.mark.parametrize("seed", range(5))
def test_urdf_chain_equals_the_mujoco_kinematics(urdf, seed: int) -> None:
    model = mujoco.MjModel.from_xml_path(str(ROBOT.description_file()))
    kin = Kinematics(model)
    rng = np.random.default_rng(seed)
    q = rng.uniform(kin.lower, kin.upper)
    t = urdf_fk(urdf, dict(zip(ROBOT.joints, q, strict=True)), "myrmex_sensor")
    np.testing.assert_allclose(t, kin.fk_matrix(q), atol=1e-6)
    # ... and MuJoCo's own body poses for the pad body and the other bodies
    data = mujoco.MjData(model)
    data.qpos[kin.qadr] = q
    mujoco.mj_kinematics(model, data)
    for name in FRAMES[1:-1]:
        tb = urdf_fk(urdf, dict(zip(ROBOT.joints, q, strict=True)), name)
        body = model.body(name).id
        np.testing.assert_allclose(tb[:3, 3], data.xpos[body], atol=1e-6)
        np.testing.assert_allclose(tb[:3, :3], quat_to_mat(data.xquat[body]), atol=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_rpy_round_trips(seed: int) -> None:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=4)
    mat = quat_to_mat(quat / np.linalg.norm(quat))
    np.testing.assert_allclose(rpy_to_mat(mat_to_rpy(mat)), mat, atol=1e-12)
    lock = rpy_to_mat([0.0, math.pi / 2, 0.3]) @ rpy_to_mat([0.4, 0.0, 0.0])  # gimbal lock
    np.testing.assert_allclose(rpy_to_mat(mat_to_rpy(lock)), lock, atol=1e-9)


def test_main_prints_the_urdf(capsys) -> None:
    assert main([]) == 0
    assert ET.fromstring(capsys.readouterr().out.split("\n", 1)[1]).get("name") == "lwr4_myrmex"
