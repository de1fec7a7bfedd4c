"""The driver contract's clauses as pytest checks (run them with `driver_conformance GRAPH`).

Each check names its clause of docs/driver_contract.md ([C1] .. [C9]) in its failure message.
The driver's graph runs in its own ROS domain; this process talks to it with one rclpy node.
"""

from __future__ import annotations

import math
import os
import subprocess
import time
from collections.abc import Callable

import numpy as np
import pytest
import rclpy
from haptic_description.kinematics import Kinematics
from haptic_description.robot import default_robot
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data

from .processes import DomainLease, resolve_executable, spawn, stop

GRAPH = os.environ.get("HAPTIC_CONFORMANCE_GRAPH", "")
MOTION = os.environ.get("HAPTIC_CONFORMANCE_MOTION", "0") == "1"
TIMEOUT = float(os.environ.get("HAPTIC_CONFORMANCE_TIMEOUT", "30"))
EMULATE = ("--emulate",) if os.environ.get("HAPTIC_CONFORMANCE_EMULATE") == "1" else ()
TOPICS = {  # contract name -> (type, frame_id)
    "/joint_states": ("sensor_msgs/msg/JointState", None),
    "/ft_sensor/wrench": ("geometry_msgs/msg/WrenchStamped", "ft_sensor"),
    "/tactile/image": ("sensor_msgs/msg/Image", "myrmex_sensor"),
}
COMMAND = "/joint_impedance_command"
needs_motion = pytest.mark.skipif(not MOTION, reason="sends commands: run with --allow-motion")


class Driver:
    """The driver under test and what it publishes (every message, with its arrival time)."""

    def __init__(self) -> None:
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import Image, JointState

        self.lease = None
        domain = os.environ.get("HAPTIC_CONFORMANCE_DOMAIN")
        if domain is None:
            self.lease = DomainLease()
            domain = str(self.lease.domain_id)
        env = {**os.environ, "ROS_DOMAIN_ID": domain, "PYTHONUNBUFFERED": "1"}
        self.proc = spawn([str(resolve_executable("haptic_bringup", "haptic_launch")), GRAPH,
                           "--domain-id", domain, *EMULATE], env=env, stdout=subprocess.DEVNULL)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(domain))
        self.node = rclpy.create_node(f"driver_conformance_{os.getpid()}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.msgs: dict[str, list] = {t: [] for t in TOPICS}
        for topic, typ in (("/joint_states", JointState), ("/ft_sensor/wrench", WrenchStamped),
                           ("/tactile/image", Image)):
            self.node.create_subscription(
                typ, topic, lambda m, t=topic: self.msgs[t].append((time.monotonic(), m)),
                qos_profile_sensor_data)
        self.cmd = self.node.create_publisher(JointImpedanceCommand, COMMAND, 10)
        self.info_client = self.node.create_client(GetDriverInfo, "/driver/info")
        self.robot = default_robot()
        self.kin = Kinematics.from_description()

    def spin(self, seconds: float, until: Callable[[], bool] = lambda: False) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if until():
                return True
            if self.proc.poll() is not None:
                raise AssertionError(f"the driver's graph exited ({self.proc.returncode})")
            self.executor.spin_once(timeout_sec=0.01)
        return until()

    def info(self) -> GetDriverInfo.Response:
        fut = self.info_client.call_async(GetDriverInfo.Request())
        assert self.spin(5.0, fut.done), "[C1] driver/info does not answer"
        return fut.result()

    def q(self) -> np.ndarray:
        return np.array(self.msgs["/joint_states"][-1][1].position)

    def send(self, q, repeat: int = 1, period: float = 0.008, **kw) -> None:
        for _ in range(repeat):
            self.cmd.publish(JointImpedanceCommand(
                name=list(self.robot.joints), position=[float(v) for v in q], **kw))
            self.spin(period)

    def close(self) -> None:
        stop([self.proc], grace_s=3.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        if self.lease is not None:
            self.lease.release()


@pytest.fixture(scope="module")
def driver():
    if not GRAPH:
        pytest.fail("no driver graph: run through `driver_conformance GRAPH`")
    d = Driver()
    try:
        ok = d.spin(TIMEOUT, lambda: all(d.msgs.values()) and d.info_client.service_is_ready()
                    and d.cmd.get_subscription_count() > 0)
        if not ok:
            missing = [t for t, m in d.msgs.items() if not m]
            if not d.info_client.service_is_ready():
                missing.append("/driver/info (service)")
            if d.cmd.get_subscription_count() == 0:
                missing.append(f"{COMMAND} (no subscriber)")
            pytest.fail(f"[C1] after {TIMEOUT:g} s the driver still lacks: {missing}")
        d.spin(1.5)  # a second of data for the rate checks
        yield d
    finally:
        d.close()


def test_c1_names_and_types(driver) -> None:
    types = dict(driver.node.get_topic_names_and_types())
    for topic, (typ, _) in TOPICS.items():
        assert types.get(topic) == [typ], f"[C1] {topic} must be {typ}, is {types.get(topic)}"
    subs = driver.node.get_subscriptions_info_by_topic(COMMAND)
    assert any(s.topic_type == "haptic_msgs/msg/JointImpedanceCommand" for s in subs), \
        f"[C1] nobody takes haptic_msgs/msg/JointImpedanceCommand on {COMMAND}"


def test_c2_joints_and_limits(driver) -> None:
    info, robot = driver.info(), driver.robot
    assert info.mode in ("sim", "mock", "hardware"), f"[C2] mode {info.mode!r}"
    assert list(info.joint_names) == list(robot.joints), \
        f"[C2] joint names {list(info.joint_names)} are not the robot's {list(robot.joints)}"
    margin = float(robot.robot["joint_limit_margin"])
    np.testing.assert_allclose(info.joint_lower, driver.kin.lower + margin, atol=1e-6,
                               err_msg="[C2] joint_lower is not the description's range + "
                                       "robot.yaml's joint_limit_margin")
    np.testing.assert_allclose(info.joint_upper, driver.kin.upper - margin, atol=1e-6,
                               err_msg="[C2] joint_upper is not the description's range - "
                                       "robot.yaml's joint_limit_margin")
    np.testing.assert_allclose(info.max_stiffness, robot.impedance.max_stiffness,
                               err_msg="[C2] max_stiffness is not robot.yaml's")
    np.testing.assert_allclose(info.max_damping, robot.impedance.max_damping,
                               err_msg="[C2] max_damping is not robot.yaml's")
    assert 0 < info.max_command_step <= robot.robot["max_command_step"] + 1e-12, \
        f"[C2] max_command_step {info.max_command_step} is 0 or above robot.yaml's"
    for _, m in driver.msgs["/joint_states"][-20:]:
        assert list(m.name) == list(robot.joints), f"[C2] joint_states names {list(m.name)}"
        for field in ("position", "velocity", "effort"):
            v = np.asarray(getattr(m, field))
            assert v.shape == (len(robot.joints),) and np.all(np.isfinite(v)), \
                f"[C2] joint_states.{field} must be {len(robot.joints)} finite values"


def test_c3_frames_units_and_values(driver) -> None:
    for topic, (_, frame) in TOPICS.items():
        if frame is not None:
            got = {m.header.frame_id for _, m in driver.msgs[topic][-20:]}
            assert got == {frame}, f"[C3] {topic} frame_id must be {frame!r}, got {got}"
    for _, m in driver.msgs["/ft_sensor/wrench"][-20:]:
        w = m.wrench
        v = [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
        assert all(map(math.isfinite, v)), f"[C3] wrench must be finite, got {v}"
    for _, m in driver.msgs["/tactile/image"][-20:]:
        assert (m.height, m.width, m.encoding, m.step) == (16, 16, "32FC1", 64), \
            f"[C3] tactile/image must be 16x16 32FC1 packed, got {m.height}x{m.width} " \
            f"{m.encoding} step {m.step}"
        img = np.frombuffer(bytes(m.data), dtype=np.float32)
        assert img.size == 256 and np.all(np.isfinite(img)) and img.min() >= 0.0 \
            and img.max() <= 1.0, "[C3] pressure must be 256 finite values in [0, 1]"


def _stamps(msgs) -> np.ndarray:
    return np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in msgs])


def test_c4_stamps_and_rates(driver) -> None:
    info = driver.info()
    for topic, rate in (("/joint_states", info.state_rate), ("/ft_sensor/wrench",
                                                             info.state_rate),
                        ("/tactile/image", info.tactile_rate)):
        t = _stamps(driver.msgs[topic])
        assert np.all(np.diff(t) >= 0), f"[C4] {topic} stamps go backwards"
        if info.lockstep:
            continue  # a lockstep driver advances per command: no rate of its own
        assert len(t) > 20, f"[C4] {topic}: only {len(t)} messages in the window"
        step = np.median(np.diff(t))
        assert step == pytest.approx(1.0 / rate, rel=0.05), \
            f"[C4] {topic} stamps are {step * 1e3:.2f} ms apart, the rate says {1e3 / rate:.2f}"
        arrivals = np.array([a for a, _ in driver.msgs[topic]])
        wall = len(arrivals[arrivals > arrivals[-1] - 1.0])
        assert wall >= 0.7 * rate, f"[C4] {topic} arrives at {wall} Hz, the rate says {rate:g}"


def test_c5_qos_is_compatible(driver) -> None:
    for topic in TOPICS:
        pubs = driver.node.get_publishers_info_by_topic(topic)
        assert pubs, f"[C5] no publisher on {topic}"
        # a sensor-data (best-effort) subscriber is compatible with any reliability; the
        # contract asks for best effort so a slow reader never back-pressures the driver
        assert all(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in pubs), \
            f"[C5] {topic} must be published best effort (sensor-data QoS)"
    subs = [s for s in driver.node.get_subscriptions_info_by_topic(COMMAND)
            if not s.node_name.startswith("driver_conformance")]
    assert all(s.qos_profile.reliability == ReliabilityPolicy.RELIABLE for s in subs), \
        f"[C5] {COMMAND} must be taken reliably (a lost command is a lost cycle)"


def _still(driver, seconds: float) -> float:
    """Largest joint motion (rad) over `seconds` while no valid command arrives."""
    q0 = driver.q()
    driver.spin(seconds)
    return float(np.abs(driver.q() - q0).max())


@needs_motion
def test_c6_bad_commands_are_rejected_without_motion(driver) -> None:
    info = driver.info()
    q = driver.q()
    lower, upper = np.asarray(info.joint_lower), np.asarray(info.joint_upper)
    over = q.copy()
    over[0] += 2.0 * info.max_command_step
    out = q.copy()
    out[1] = upper[1] + 0.05
    nan = q.copy()
    nan[2] = math.nan
    bad = {
        "NaN": dict(position=nan.tolist()),
        "wrong size": dict(position=q[:-1].tolist()),
        "outside the joint range": dict(position=out.tolist()),
        "a jump over max_command_step": dict(position=over.tolist()),
        "negative stiffness": dict(position=q.tolist(), stiffness=[-1.0] * len(q)),
        "stiffness over the maximum": dict(
            position=q.tolist(), stiffness=(np.asarray(info.max_stiffness) * 2).tolist()),
    }
    for what, fields in bad.items():
        rejected = driver.info().rejected_commands
        for _ in range(5):
            driver.cmd.publish(JointImpedanceCommand(name=list(info.joint_names), **fields))
            driver.spin(0.01)
        driver.cmd.publish(JointImpedanceCommand(name=["not_a_joint"] * len(q),
                                                 position=q.tolist()))
        moved = _still(driver, 0.4)
        after = driver.info().rejected_commands
        assert after >= rejected + 5, f"[C6] a command with {what} was not rejected " \
            f"(rejected_commands {rejected} -> {after})"
        assert moved < 2e-3, f"[C6] a command with {what} moved the arm {moved:.4f} rad"
        assert np.all(driver.q() >= lower - 1e-6) and np.all(driver.q() <= upper + 1e-6)


@needs_motion
def test_c7_a_small_slow_step_is_followed(driver) -> None:
    info = driver.info()
    q0 = driver.q()
    target = q0.copy()
    target[-1] += 0.02  # the wrist joint, 0.02 rad over 1 s
    n = round(1.0 * (info.state_rate or 125.0))
    for k in range(1, n + 1):
        driver.send(q0 + (target - q0) * k / n)
    driver.send(target, repeat=int(0.5 * (info.state_rate or 125.0)))
    err = np.abs(driver.q() - target)
    assert err.max() < 5e-3, f"[C7] the arm is {err.max():.4f} rad from a 0.02 rad step " \
        "target 0.5 s after it (tolerance 0.005)"


@needs_motion
def test_c8_stale_commands_are_held(driver) -> None:
    info = driver.info()
    q0 = driver.q()
    driver.send(q0, repeat=20)  # a valid stream, then silence
    if info.lockstep:
        moved = _still(driver, 1.0)
        assert moved < 1e-3, f"[C8] a lockstep driver moved {moved:.4f} rad without commands"
        return
    driver.spin(info.command_timeout + 0.3)
    moved = _still(driver, 1.0)
    assert moved < 1e-3, f"[C8] the arm drifted {moved:.4f} rad after command_timeout"
    # after the hold a command must start again from the measured position
    q = driver.q()
    far = q.copy()
    far[0] += 0.9 * info.max_command_step
    rejected = driver.info().rejected_commands
    driver.send(far, repeat=3)
    assert driver.info().rejected_commands == rejected, \
        "[C8] a command within max_command_step of the measured position was rejected after " \
        "the hold"
    driver.send(q, repeat=10)
