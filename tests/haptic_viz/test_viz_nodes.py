"""robot_state_publisher and tactile_viz as real processes on the mock driver, and the sim's
scene frames on /tf_static: what a viewer (RViz, Foxglove) subscribes to arrives and is right.

The first messages after discovery can be lost, so every check waits for a message that
satisfies it instead of taking the first one.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator

import numpy as np
import pytest
from haptic_bringup.graph_harness import RosGraph
from haptic_bringup.graph_spec import share_dir
from haptic_common.zones import ZoneConfig
from haptic_description.kinematics import Kinematics, quat_to_mat
from haptic_description.robot import default_robot
from haptic_description.urdf import robot_urdf
from haptic_msgs.srv import PlaceObject, ResetSim
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

ROBOT = default_robot()
KIN = Kinematics.from_description()
ZONES = ZoneConfig.load().zones
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
ARM = [f"lwr_link_{i}" for i in range(1, 8)]


def key(stamp) -> tuple[int, int]:
    return (stamp.sec, stamp.nanosec)


def matrix(tf) -> np.ndarray:
    r, t = tf.transform.rotation, tf.transform.translation
    out = np.eye(4)
    out[:3, :3] = quat_to_mat([r.w, r.x, r.y, r.z])
    out[:3, 3] = (t.x, t.y, t.z)
    return out


def chain(by_child: dict, tip: str) -> np.ndarray:
    out, frame = np.eye(4), tip
    while frame != "world":
        out = matrix(by_child[frame]) @ out
        frame = by_child[frame].header.frame_id
    return out


class Viewer:
    """The test's subscriptions, as a viewer makes them."""

    def __init__(self, g: RosGraph) -> None:
        self.g, node = g, g.node
        self.joints: dict[tuple[int, int], list[float]] = {}
        self.tf: list[TFMessage] = []
        self.static: dict[str, object] = {}
        self.latest: dict[str, object] = {}
        node.create_subscription(JointState, "joint_states", self._on_joints,
                                 qos_profile_sensor_data)
        node.create_subscription(TFMessage, "/tf", self.tf.append, 100)
        node.create_subscription(TFMessage, "/tf_static", self._on_static, LATCHED)
        for topic, typ in (("tactile/image_mono8", Image), ("tactile/markers", MarkerArray)):
            node.create_subscription(typ, topic, lambda m, t=topic: self.latest.__setitem__(t, m),
                                     1)

    def _on_joints(self, msg: JointState) -> None:
        self.joints[key(msg.header.stamp)] = list(msg.position)

    def _on_static(self, msg: TFMessage) -> None:
        for t in msg.transforms:
            self.static[t.child_frame_id] = t


@pytest.fixture(scope="module")
def mock_graph(tmp_path_factory) -> Iterator[tuple[RosGraph, Viewer]]:
    g = RosGraph(tmp_path_factory.mktemp("viz") / "logs")
    try:
        viewer = Viewer(g)
        g.start("mock_driver", "haptic_drivers", "mock_driver",
                params=[share_dir("haptic_drivers") / "config/mock_driver.yaml"],
                parameters={"lockstep": False})
        viz = share_dir("haptic_viz") / "config"
        g.start("robot_state_publisher", "haptic_viz", "robot_state_publisher",
                params=[viz / "robot_state_publisher.yaml"])
        g.start("tactile_viz", "haptic_viz", "tactile_viz", params=[viz / "tactile_viz.yaml"])
        yield g, viewer
    finally:
        g.close()


def test_tf_follows_the_joint_states_through_the_kinematics(mock_graph) -> None:
    g, v = mock_graph

    def matched() -> bool:
        return any(key(m.transforms[0].header.stamp) in v.joints for m in v.tf if m.transforms)

    g.spin_until(lambda: matched() and {"lwr_base", "myrmex_sensor"} <= set(v.static), 30,
                 "/tf stamped as a received joint state, and /tf_static")
    msg = next(m for m in v.tf if m.transforms and key(m.transforms[0].header.stamp) in v.joints)
    assert [t.child_frame_id for t in msg.transforms] == ARM
    assert [t.header.frame_id for t in msg.transforms] == ["lwr_base", *ARM[:-1]]
    assert len({key(t.header.stamp) for t in msg.transforms}) == 1
    q = v.joints[key(msg.transforms[0].header.stamp)]
    by_child = {**v.static, **{t.child_frame_id: t for t in msg.transforms}}
    np.testing.assert_allclose(chain(by_child, "myrmex_sensor"), KIN.fk_matrix(q), atol=1e-6)


def test_tf_static_has_the_fixed_frames_and_the_zones(mock_graph) -> None:
    g, v = mock_graph
    want = {"lwr_base", "lwr_flange", "ft_sensor", "myrmex", "myrmex_sensor",
            *(f"zone/{z}" for z in ZONES)}
    g.spin_until(lambda: want <= set(v.static), 30, f"/tf_static frames {sorted(want)}")
    assert v.static["lwr_base"].header.frame_id == "world"
    for name, zone in ZONES.items():
        np.testing.assert_allclose(matrix(v.static[f"zone/{name}"]), zone.transform(),
                                   atol=1e-9)


def test_a_late_viewer_gets_the_robot_description(mock_graph) -> None:
    g, v = mock_graph
    g.spin_until(lambda: bool(v.tf), 30, "/tf (the graph is up)")
    got: list[String] = []
    g.node.create_subscription(String, "robot_description", got.append,
                               QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                          durability=DurabilityPolicy.TRANSIENT_LOCAL))
    g.spin_until(lambda: bool(got), 20, "robot_description (transient local)")
    assert got[0].data == robot_urdf()
    root = ET.fromstring(got[0].data)
    assert [j.get("name") for j in root.iter("joint") if j.get("type") == "revolute"] == \
        list(ROBOT.joints)


def test_tactile_views_arrive_with_the_right_sizes(mock_graph) -> None:
    g, v = mock_graph
    g.spin_until(lambda: {"tactile/image_mono8", "tactile/markers"} <= set(v.latest), 30,
                 "tactile/image_mono8 and tactile/markers")
    img = v.latest["tactile/image_mono8"]
    assert (img.height, img.width, img.encoding, img.step) == (128, 128, "mono8", 128)
    assert len(img.data) == 128 * 128 and img.header.frame_id == "myrmex_sensor"
    (marker,) = v.latest["tactile/markers"].markers
    assert marker.type == Marker.CUBE_LIST and marker.header.frame_id == "myrmex_sensor"
    assert len(marker.points) == len(marker.colors) == 256
    xs = sorted({round(p.x, 6) for p in marker.points})
    assert len(xs) == 16 and xs[0] == pytest.approx(-0.0375) and xs[-1] == pytest.approx(0.0375)


def test_bad_inputs_are_dropped_with_a_warning(mock_graph) -> None:
    g, _ = mock_graph
    pub_joints = g.node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    bad_image = g.node.create_publisher(Image, "bad/image", qos_profile_sensor_data)
    out: list[Image] = []
    g.node.create_subscription(Image, "bad/image_mono8", out.append, 10)
    g.start("tactile_viz_bad", "haptic_viz", "tactile_viz",
            parameters={"max_rate": 0.0},
            remappings={"tactile/image": "/bad/image", "tactile/image_mono8": "/bad/image_mono8",
                        "tactile/markers": "/bad/markers"})
    wrong = Image(height=8, width=8, encoding="32FC1", step=32, data=bytes(8 * 8 * 4))
    mono = Image(height=16, width=16, encoding="mono8", step=16, data=bytes(256))

    for bad, why in ((wrong, "expected a 16x16 tactile image"),
                     (mono, "expected a packed 32FC1 image")):
        def warned(bad=bad, why=why) -> bool:
            bad_image.publish(bad)  # the warning is throttled to 1 s: wait for this one
            return why in g.log("tactile_viz_bad")

        g.spin_until(warned, 30, f"the warning {why!r}")

    def joint_warned() -> bool:
        pub_joints.publish(JointState(name=["gripper"], position=[0.0]))
        return "dropped a joint state" in g.log("robot_state_publisher")

    g.spin_until(joint_warned, 30, "robot_state_publisher's warning")
    assert "unknown joints ['gripper']" in g.log("robot_state_publisher")
    assert out == []  # nothing published for a bad image


def test_the_sim_publishes_the_scene_on_tf_static(ros_graph) -> None:
    g = ros_graph
    static: dict[str, object] = {}

    def on_static(msg: TFMessage) -> None:
        for t in msg.transforms:
            static[t.child_frame_id] = t

    g.node.create_subscription(TFMessage, "/tf_static", on_static, LATCHED)
    g.start("haptic_sim", "haptic_sim", "sim_node", parameters={"real_time_factor": 1.0})
    objects = ("cuboid", "prism", "half_cylinder", "house")
    want = {"table", *(f"object/{o}" for o in objects)}
    g.spin_until(lambda: want <= set(static), 30, f"/tf_static {sorted(want)}")
    assert all(static[f].header.frame_id == "world" for f in want)
    place = g.client(PlaceObject, "sim/place_object")
    assert g.call(place, PlaceObject.Request(object="house", zone="zone_2")).success
    zone = ZONES["zone_2"]

    def placed() -> bool:
        return np.allclose(matrix(static["object/house"])[:3, 3], zone.origin, atol=1e-9)

    g.spin_until(placed, 20, "object/house at zone_2's origin")
    np.testing.assert_allclose(matrix(static["object/house"])[:3, :3], zone.rotation(),
                               atol=1e-9)
    assert matrix(static["object/cuboid"])[2, 3] < 0  # parked below the floor
    reset = g.client(ResetSim, "sim/reset")
    assert g.call(reset, ResetSim.Request(clear_objects=True)).success
    g.spin_until(lambda: not placed(), 20, "object/house parked after the reset")
