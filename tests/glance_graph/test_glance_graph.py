"""The robot stack as real processes: sim (lockstep) + Cartesian controller + glance controller."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from haptic_msgs.msg import ControllerState, GlanceState
from haptic_msgs.srv import ExecuteGlance, PlaceObject
from haptic_sim.messages import msg_to_image, to_seconds
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

R = ExecuteGlance.Response
MAX_FORCE = 15.0  # glance_controller.yaml max_force


class Stack:
    def __init__(self, g) -> None:
        self.g = g
        self.start_sim()
        g.start("cartesian_impedance_controller", "haptic_glance_controller",
                "cartesian_controller_node",
                params=[_share("haptic_glance_controller",
                               "config/cartesian_impedance_controller.yaml")])
        g.start("glance_controller", "haptic_glance_controller", "glance_node",
                params=[_share("haptic_glance_controller", "config/glance_controller.yaml")])
        self.joints: list[JointState] = []
        g.node.create_subscription(JointState, "joint_states", self.joints.append,
                                   qos_profile_sensor_data)
        self.glance = g.client(ExecuteGlance, "execute_glance", timeout=30)
        self.place_client = g.client(PlaceObject, "sim/place_object", timeout=30)
        g.spin_until(lambda: len(self.joints) > 0, 20, "joint states")

    def start_sim(self) -> None:
        self.g.start("haptic_sim", "haptic_sim", "sim_node",
                     params=[_share("haptic_sim", "config/sim.yaml")],
                     parameters={"lockstep": True})

    def place(self, obj: str, zone: str = "zone_1") -> None:
        res = self.g.call(self.place_client, PlaceObject.Request(object=obj, zone=zone))
        assert res.success, res.message

    def run(self, x: float, phi: float, zone: str = "zone_1") -> ExecuteGlance.Response:
        return self.g.call(self.glance, ExecuteGlance.Request(zone=zone, x=x, phi=phi),
                           timeout=60)


def _share(pkg: str, rel: str) -> str:
    from haptic_bringup.graph_spec import share_dir

    return str(share_dir(pkg) / rel)


@pytest.fixture
def stack(ros_graph) -> Stack:
    return Stack(ros_graph)


def test_glances_on_the_cuboid_top_and_edge_and_a_housing_hit(stack):
    stack.place("cuboid")
    top = stack.run(0.0, 0.0)
    assert top.outcome == R.SUCCESS, top.message
    img = msg_to_image(top.pressure)
    assert (img > 0.05).mean() > 0.9 and img.max() >= 0.25
    assert top.wrench.header.frame_id == "ft_sensor"
    assert top.sensor_pose.pose.position.z == pytest.approx(0.75 + 0.05, abs=0.004)
    assert to_seconds(top.go_down_duration) > 0 and top.wall_time > 0

    edge = stack.run(0.5, 0.2 * math.pi)
    assert edge.outcome == R.SUCCESS, edge.message
    img = msg_to_image(edge.pressure)
    cols = set(np.nonzero(img > 0.05)[1].tolist())
    assert 0 < len(cols) <= 3 and (img > 0.05).sum() >= 12  # a line along the pad's y axis

    hit = stack.run(-0.15, -0.25 * math.pi)  # the tilted housing meets the top face first
    assert hit.outcome in (R.HIGH_FORCE, R.DEVIATION), hit.message
    assert len(hit.pressure.data) == 0
    assert hit.peak_force <= 1.2 * MAX_FORCE


@pytest.mark.parametrize(("zone", "x", "phi", "why"), [
    ("zone_1", math.nan, 0.0, "finite"),
    ("zone_1", 1.5, 0.0, "outside"),
    ("zone_1", 0.0, 0.31 * math.pi, "outside"),
    ("zone_7", 0.0, 0.0, "unknown zone"),
])
def test_invalid_requests_are_rejected_without_motion(stack, zone, x, phi, why):
    before = np.array(stack.joints[-1].position)
    res = stack.run(x, phi, zone)
    assert res.outcome == R.INVALID and why in res.message
    stack.g.spin_until(lambda: True, 1, "spin")
    time.sleep(0.3)
    stack.g.executor.spin_once(timeout_sec=0.1)
    np.testing.assert_allclose(np.array(stack.joints[-1].position), before, atol=1e-6)


def test_a_second_request_while_one_runs_is_busy(stack):
    stack.place("prism")
    first = stack.glance.call_async(ExecuteGlance.Request(zone="zone_1", x=0.0, phi=0.0))
    time.sleep(0.3)
    second = stack.g.call(stack.glance, ExecuteGlance.Request(zone="zone_1", x=0.1, phi=0.0))
    assert second.outcome == R.BUSY
    stack.g.spin_until(first.done, 60, "the first glance")
    assert first.result().outcome == R.SUCCESS, first.result().message


def test_killing_the_sim_mid_glance_errors_fast_and_a_restart_recovers(stack):
    stack.place("cuboid")
    states: list[GlanceState] = []
    stack.g.node.create_subscription(GlanceState, "glance/state", states.append, 10)
    fut = stack.glance.call_async(ExecuteGlance.Request(zone="zone_1", x=0.0, phi=0.0))
    stack.g.spin_until(lambda: any(s.state == GlanceState.GO_DOWN for s in states), 30,
                       "the glance to reach Go Down")
    assert not fut.done()
    stack.g.kill("haptic_sim")
    killed = time.monotonic()
    stack.g.spin_until(fut.done, 10, "the aborted glance")
    assert time.monotonic() - killed < 2.0
    assert fut.result().outcome == R.ERROR and "lost" in fut.result().message
    t_dead = to_seconds(stack.joints[-1].header.stamp)
    stack.start_sim()  # a fresh sim: home pose, empty zones, sim time from 0
    # DDS keeps a SIGKILLed participant's endpoints until their lease expires: wait for the new
    # sim's own data, then talk to it through fresh clients.
    ctrl: list[ControllerState] = []
    stack.g.node.create_subscription(ControllerState, "controller/state", ctrl.append, 10)
    stack.g.spin_until(lambda: to_seconds(stack.joints[-1].header.stamp) < t_dead, 30,
                       "joint states of the restarted sim")
    stack.g.spin_until(lambda: ctrl and to_seconds(ctrl[-1].header.stamp) < t_dead, 30,
                       "the controller to see the restarted sim")
    stack.place_client = stack.g.client(PlaceObject, "sim/place_object", timeout=30)
    stack.place("cuboid")
    for _ in range(5):  # the glance node may still be discovering the new sim: it says so
        res = stack.run(0.0, 0.0)
        if not (res.outcome == R.ERROR and "no tactile data" in res.message):
            break
    assert res.outcome == R.SUCCESS, res.message


def test_a_missing_controller_gets_a_clear_error(ros_graph):
    ros_graph.start("haptic_sim", "haptic_sim", "sim_node",
                    params=[_share("haptic_sim", "config/sim.yaml")], parameters={"lockstep": True})
    ros_graph.start("glance_controller", "haptic_glance_controller", "glance_node",
                    params=[_share("haptic_glance_controller", "config/glance_controller.yaml")])
    glance = ros_graph.client(ExecuteGlance, "execute_glance", timeout=30)
    res = ros_graph.call(glance, ExecuteGlance.Request(zone="zone_1", x=0.0, phi=0.0))
    assert res.outcome == R.ERROR and "no Cartesian controller" in res.message
