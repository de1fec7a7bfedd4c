"""The robot stack as real processes: sim (lockstep) + Cartesian controller + glance controller."""

from __future__ import annotations

import math
import signal
import subprocess
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from haptic_bringup.processes import resolve_executable
from haptic_common.messages import msg_to_image, to_seconds
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import ControllerState, GlanceState
from haptic_msgs.srv import PlaceObject
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

R = ExecuteGlance.Result
MAX_FORCE = 15.0  # glance_controller.yaml max_force


class Stack:
    def __init__(self, g, sim_parameters: dict | None = None) -> None:
        self.g = g
        self.sim_parameters = sim_parameters or {}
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
        self.glance = g.action_client(ExecuteGlance, "execute_glance", timeout=30)
        self.place_client = g.client(PlaceObject, "sim/place_object", timeout=30)
        g.spin_until(lambda: len(self.joints) > 0, 20, "joint states")

    def start_sim(self) -> None:
        self.g.start("haptic_sim", "haptic_sim", "sim_node",
                     params=[_share("haptic_sim", "config/sim.yaml")],
                     parameters={"lockstep": True, **self.sim_parameters})

    def place(self, obj: str, zone: str = "zone_1") -> None:
        res = self.g.call(self.place_client, PlaceObject.Request(object=obj, zone=zone))
        assert res.success, res.message

    def run(self, x: float, phi: float, zone: str = "zone_1") -> ExecuteGlance.Result:
        return self.g.run_action(self.glance, ExecuteGlance.Goal(zone=zone, x=x, phi=phi),
                                 timeout=60)[0]

    def start_glance(self, x: float, phi: float, zone: str = "zone_1", feedback=None):
        return self.g.send_goal(self.glance, ExecuteGlance.Goal(zone=zone, x=x, phi=phi),
                                feedback=feedback)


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
    first = stack.start_glance(0.0, 0.0)
    time.sleep(0.3)
    second, status = stack.g.run_action(stack.glance, ExecuteGlance.Goal(zone="zone_1", x=0.1))
    assert second.outcome == R.BUSY and status == GoalStatus.STATUS_ABORTED
    res, status = stack.g.result(first, 60)
    assert res.outcome == R.SUCCESS and status == GoalStatus.STATUS_SUCCEEDED, res.message


def test_a_cancelled_glance_goes_back_up_and_ends_canceled(stack):
    stack.place("cuboid")
    poses: list[PoseStamped] = []
    stack.g.node.create_subscription(PoseStamped, "current_pose", poses.append,
                                     qos_profile_sensor_data)
    feedback: list = []
    handle = stack.start_glance(0.0, 0.0, feedback=lambda m: feedback.append(m.feedback))
    stack.g.spin_until(lambda: any(f.phase == GlanceState.GO_DOWN for f in feedback), 30,
                       "feedback from Go Down")
    cancel = handle.cancel_goal_async()
    stack.g.spin_until(cancel.done, 10, "the cancel answer")
    res, status = stack.g.result(handle, 30)
    assert status == GoalStatus.STATUS_CANCELED and res.outcome == R.CANCELED, res.message
    assert "GO_DOWN" in res.message and len(res.pressure.data) == 0
    assert feedback[-1].phase == GlanceState.GO_UP  # it went back up before it ended
    stack.g.spin_until(lambda: len(poses) > 0, 5, "the measured pose")
    # the arm stands at the approach height again: 0.10 m above the table top (0.75 m)
    assert poses[-1].pose.position.z == pytest.approx(0.85, abs=0.005)
    assert stack.run(0.0, 0.0).outcome == R.SUCCESS  # the next glance runs normally


def test_killing_the_sim_mid_glance_errors_fast_and_a_restart_recovers(stack):
    stack.place("cuboid")
    states: list[GlanceState] = []
    stack.g.node.create_subscription(GlanceState, "glance/state", states.append, 10)
    handle = stack.start_glance(0.0, 0.0)
    stack.g.spin_until(lambda: any(s.state == GlanceState.GO_DOWN for s in states), 30,
                       "the glance to reach Go Down")
    stack.g.kill("haptic_sim")
    killed = time.monotonic()
    res, status = stack.g.result(handle, 10)
    assert time.monotonic() - killed < 2.0
    assert res.outcome == R.ERROR and "lost" in res.message
    assert status == GoalStatus.STATUS_ABORTED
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
        if not (res.outcome == R.ERROR and "no data on" in res.message):
            break
    assert res.outcome == R.SUCCESS, res.message


def test_a_missing_controller_gets_a_clear_error(ros_graph):
    ros_graph.start("haptic_sim", "haptic_sim", "sim_node",
                    params=[_share("haptic_sim", "config/sim.yaml")], parameters={"lockstep": True})
    ros_graph.start("glance_controller", "haptic_glance_controller", "glance_node",
                    params=[_share("haptic_glance_controller", "config/glance_controller.yaml")])
    glance = ros_graph.action_client(ExecuteGlance, "execute_glance", timeout=30)
    res, _ = ros_graph.run_action(glance, ExecuteGlance.Goal(zone="zone_1", x=0.0, phi=0.0))
    assert res.outcome == R.ERROR and "no Cartesian controller" in res.message


@pytest.fixture
def paced_stack(ros_graph) -> Stack:
    """Lockstep at real time: a glance takes its sim time in wall time, so a signal sent on a
    phase change lands in that phase (at full speed the glance can end first under load)."""
    return Stack(ros_graph, {"real_time_factor": 1.0})


def test_ctrl_c_in_glance_cli_cancels_the_running_glance(paced_stack):
    stack = paced_stack
    states: list[GlanceState] = []
    stack.g.node.create_subscription(GlanceState, "glance/state", states.append, 10)
    cli = subprocess.Popen([str(resolve_executable("haptic_glance_controller", "glance_cli")),
                            "--x", "0.0", "--phi", "0.0"], env=stack.g.env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           # a suite started in the background (`cmd &`) inherits SIGINT
                           # ignored, and Python then never raises KeyboardInterrupt
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        stack.g.spin_until(lambda: any(s.state == GlanceState.GO_DOWN for s in states), 30,
                           "the CLI's glance to reach Go Down")
        cli.send_signal(signal.SIGINT)
        _, err = cli.communicate(timeout=20)
    finally:
        cli.kill()
    assert cli.returncode == 130 and "cancelled" in err, err
    stack.g.spin_until(lambda: states[-1].state == GlanceState.DONE, 10, "the end of the glance")
    assert states[-1].outcome == R.CANCELED
