"""tf_tree: the transforms robot_state_publisher publishes, checked against the MuJoCo FK and
the zones file (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from haptic_common.zones import ZoneConfig
from haptic_description.kinematics import Kinematics, quat_to_mat
from haptic_description.robot import default_robot
from haptic_description.urdf import robot_urdf
from haptic_viz.tf_tree import TfTree, Transform, parse_urdf

ROBOT = default_robot()
ZONES = ZoneConfig.load().zones
KIN = Kinematics.from_description()


def matrix(t: Transform) -> np.ndarray:
    x, y, z, w = t.quat
    out = np.eye(4)
    out[:3, :3] = quat_to_mat([w, x, y, z])
    out[:3, 3] = t.xyz
    return out


def chain(transforms: list[Transform], tip: str, root: str = "world") -> np.ndarray:
    """root <- tip composed from parent/child transforms, as a TF listener would."""
    by_child = {t.child: t for t in transforms}
    out = np.eye(4)
    frame = tip
    while frame != root:
        t = by_child[frame]
        out = matrix(t) @ out
        frame = t.parent
    return out


@pytest.fixture
def tree() -> TfTree:
    return TfTree(robot_urdf(), ZONES)


def test_static_frames_are_the_fixed_joints_and_the_zones(tree) -> None:
    static = {t.child: t for t in tree.static_transforms()}
    assert set(static) == {"lwr_base", "lwr_flange", "ft_sensor", "myrmex", "myrmex_sensor",
                           "zone/zone_1", "zone/zone_2"}
    assert static["lwr_base"].parent == "world"
    assert static["lwr_base"].xyz == pytest.approx((0.0, 0.0, 0.75))
    for name, zone in ZONES.items():
        np.testing.assert_allclose(matrix(static[f"zone/{name}"]), zone.transform(), atol=1e-12)
        assert static[f"zone/{name}"].parent == "world"
    assert TfTree(robot_urdf(), ZONES, zone_prefix="").static_transforms()[-1].child == "zone_2"


@pytest.mark.parametrize("seed", range(4))
def test_the_chain_to_the_pad_is_the_kinematics_fk(tree, seed: int) -> None:
    q = np.random.default_rng(seed).uniform(KIN.lower, KIN.upper)
    tree.update(ROBOT.joints, q)
    moving = tree.movable_transforms()
    assert [t.child for t in moving] == [f"lwr_link_{i}" for i in range(1, 8)]
    for t in moving:
        assert math.isclose(np.linalg.norm(t.quat), 1.0) and t.quat[3] >= 0
    got = chain(moving + tree.static_transforms(), "myrmex_sensor")
    np.testing.assert_allclose(got, KIN.fk_matrix(q), atol=1e-6)


def test_missing_joints_keep_their_last_value_and_unknown_ones_are_refused(tree) -> None:
    assert tree.movable_transforms() == []  # nothing received: no guessed pose
    tree.update(ROBOT.joints[:3], [0.1, 0.2, 0.3])
    assert [t.child for t in tree.movable_transforms()] == ["lwr_link_1", "lwr_link_2",
                                                           "lwr_link_3"]
    tree.update(ROBOT.joints, ROBOT.home)
    tree.update(ROBOT.joints[1:2], [0.5])  # a message with one joint: the others stay
    q = ROBOT.home.copy()
    q[1] = 0.5
    np.testing.assert_allclose(chain(tree.movable_transforms() + tree.static_transforms(),
                                     "myrmex_sensor"), KIN.fk_matrix(q), atol=1e-9)
    before = list(tree.positions.items())
    with pytest.raises(ValueError, match=r"unknown joints \['gripper'\]"):
        tree.update(["lwr_joint_1", "gripper"], [0.0, 0.0])
    with pytest.raises(ValueError, match="2 joint names but 1 positions"):
        tree.update(ROBOT.joints[:2], [0.0])
    with pytest.raises(ValueError, match="finite"):
        tree.update(ROBOT.joints[:1], [float("nan")])
    assert list(tree.positions.items()) == before  # refused messages change nothing


def test_bad_urdfs_are_refused() -> None:
    with pytest.raises(ValueError, match="does not parse"):
        parse_urdf("<robot")
    with pytest.raises(ValueError, match="floating"):
        parse_urdf('<robot><link name="a"/><link name="b"/><joint name="j" type="floating">'
                   '<parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(ValueError, match="one tree"):
        parse_urdf('<robot><link name="a"/><link name="b"/></robot>')


def test_prismatic_and_continuous_joints(tree) -> None:
    urdf = ('<robot><link name="a"/><link name="b"/><link name="c"/>'
            '<joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>'
            '<origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/></joint>'
            '<joint name="spin" type="continuous"><parent link="b"/><child link="c"/>'
            '<axis xyz="0 0 1"/></joint></robot>')
    t = TfTree(urdf)
    t.update(["slide", "spin"], [0.5, math.pi])
    slide, spin = t.movable_transforms()
    assert slide.xyz == pytest.approx((1.0, 0.5, 0.0))  # along the rotated joint axis
    assert spin.quat == pytest.approx((0.0, 0.0, 1.0, 0.0), abs=1e-12)
