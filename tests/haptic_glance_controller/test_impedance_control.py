"""CartesianImpedanceController with HapticSimulator in the loop (4 ms control period)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from haptic_common.zones import mat_to_quat, zone_sensor_pose
from haptic_description.kinematics import Kinematics
from haptic_glance_controller.impedance_control import (
    DEFAULTS,
    CartesianImpedanceController,
    Command,
    ControllerParams,
    State,
)
from haptic_glance_controller.plain_loop import PERIOD
from haptic_glance_controller.trajectory import MotionLimits
from haptic_sim.simulator import HapticSimulator
from haptic_sim.world import WorldConfig

MSGS = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / "haptic_msgs"
SOFT_K = [120.0, 120.0, 60.0, 60.0, 24.0, 16.0, 8.0]
SOFT_D = [12.6, 12.6, 6.3, 6.3, 2.5, 1.9, 0.95]


def msg_constants(path: Path) -> dict[str, int]:
    pat = re.compile(r"^\s*uint8\s+([A-Z_]+)\s*=\s*(\d+)", re.M)
    return {k: int(v) for k, v in pat.findall(path.read_text())}


def cycle(sim: HapticSimulator, ctrl: CartesianImpedanceController,
          n: int = 1) -> list[Command | None]:
    """n control cycles: read joints, update, send, step 4 ms."""
    out = []
    per = round(PERIOD / sim.timestep)
    for _ in range(n):
        cmd = ctrl.update(sim.joint_state()[0], sim.time, sim.time)
        if cmd is not None:
            sim.set_command(cmd.q, cmd.stiffness, cmd.damping)
        out.append(cmd)
        sim.step(per)
    return out


def run_until(sim: HapticSimulator, ctrl: CartesianImpedanceController, states: set[State],
              max_time: float) -> float:
    t0, peak = sim.time, 0.0
    while sim.time - t0 < max_time and ctrl.state not in states:
        cycle(sim, ctrl)
        peak = max(peak, ctrl.status().position_deviation)
    return peak


def pose(sim: HapticSimulator, zone: str, x: float, phi: float, h: float):
    t = zone_sensor_pose(sim.config.zones[zone], x, phi, h)
    return t[:3, 3], mat_to_quat(t[:3, :3])


@pytest.fixture
def ctrl(kin: Kinematics, sim: HapticSimulator) -> CartesianImpedanceController:
    c = CartesianImpedanceController(kin)
    assert c.update(sim.joint_state()[0], sim.time, sim.time) is None  # IDLE: sends nothing
    assert c.state == State.IDLE
    return c


def test_states_match_the_message() -> None:
    consts = msg_constants(MSGS / "msg" / "ControllerState.msg")
    assert consts == {s.name: s.value for s in State}


def test_defaults_are_the_robots_impedance(config: WorldConfig) -> None:
    imp = config.impedance
    for key in ("stiffness", "damping", "max_stiffness", "max_damping"):
        assert DEFAULTS[key] == imp[key]
    assert ControllerParams.from_robot(imp) == ControllerParams.from_dict(DEFAULTS)
    p = ControllerParams.from_robot(imp, {"state_timeout": 0.3, "max_linear_velocity": 0.1})
    assert p.state_timeout == 0.3 and p.limits.max_linear_velocity == 0.1


@pytest.mark.parametrize("bad", [{"state_timeout": -1.0}, {"deviation_threshold": math.nan},
                                 {"stiffness": [1.0] * 6}, {"stiffness": [6000.0] * 7},
                                 {"max_linear_velocity": 0.0}, {"no_such_key": 1}])
def test_bad_params_raise(bad: dict) -> None:
    with pytest.raises(ValueError):
        ControllerParams.from_dict(bad)


@pytest.mark.parametrize("zone, x, phi", [("zone_1", 0.3, 0.2 * np.pi),
                                          ("zone_2", -1.0, -0.3 * np.pi)])
def test_reaches_target_within_1mm(sim: HapticSimulator, ctrl: CartesianImpedanceController,
                                   zone: str, x: float, phi: float) -> None:
    pos, quat = pose(sim, zone, x, phi, 0.10)
    duration = ctrl.set_target(pos, quat, now=sim.time)
    assert ctrl.state == State.MOVING and duration > 0.5
    t0 = sim.time
    peak = run_until(sim, ctrl, {State.REACHED, State.STOPPED, State.ERROR}, duration + 1.0)
    assert ctrl.state == State.REACHED, ctrl.message
    assert sim.time - t0 >= duration
    assert peak < 0.5 * DEFAULTS["deviation_threshold"]  # free-space tracking, no false stop
    # REACHED is claimed on the measured state it saw (the sim has run one period since)
    assert np.linalg.norm(ctrl.status().actual_pos - pos) <= DEFAULTS["reach_tolerance"]
    # REACHED keeps sending the goal; the robot stays there.
    cmds = cycle(sim, ctrl, 50)
    assert all(c is not None for c in cmds)
    np.testing.assert_array_equal(cmds[0].q, cmds[-1].q)
    assert np.linalg.norm(sim.sensor_pose()[0] - pos) < 1e-3
    st = ctrl.status()
    assert st.state == State.REACHED and st.position_deviation < 1e-3
    np.testing.assert_allclose(st.target_pos, pos)


def test_obstacle_triggers_deviation_stop_and_holds(sim: HapticSimulator,
                                                    ctrl: CartesianImpedanceController) -> None:
    sim.place_object("cuboid", "zone_2")
    above = pose(sim, "zone_2", 0.0, 0.0, 0.08)
    ctrl.set_target(*above, now=sim.time)
    run_until(sim, ctrl, {State.REACHED}, 3.0)
    assert ctrl.state == State.REACHED
    # Descend softly to 2 cm above the table: 3 cm into the cuboid.
    goal = pose(sim, "zone_2", 0.0, 0.0, 0.02)
    ctrl.set_target(*goal, MotionLimits(0.02, 0.5), SOFT_K, SOFT_D, deviation_threshold=0.01,
                    now=sim.time)
    events = []
    t0 = sim.time
    while sim.time - t0 < 5.0 and ctrl.state == State.MOVING:
        cmd = cycle(sim, ctrl)[0]
        if cmd is not None and cmd.event is not None:
            events.append(cmd.event)
    assert ctrl.state == State.STOPPED, ctrl.message
    assert len(events) == 1 and events[0] is ctrl.last_event
    ev = events[0]
    assert ev.value > ev.threshold == 0.01
    top = sim.config.zones["zone_2"].origin[2] + 0.05
    assert ev.actual_pos[2] > top - 0.003  # stopped by the cuboid's top
    # Holding: the same joint target every cycle (the pose measured at the stop, soft gains).
    cmds = cycle(sim, ctrl, 100)
    q_hold = cmds[0].q
    for c in cmds:
        np.testing.assert_array_equal(c.q, q_hold)
        np.testing.assert_array_equal(c.stiffness, SOFT_K)
        assert c.event is None
    np.testing.assert_allclose(ctrl.kin.fk(q_hold)[0], ev.actual_pos, atol=1e-9)
    assert abs(sim.sensor_pose()[0][2] - ev.actual_pos[2]) < 2e-3
    assert ctrl.state == State.STOPPED and "deviation" in ctrl.message
    # A new target leaves STOPPED.
    ctrl.set_target(*above, now=sim.time)
    run_until(sim, ctrl, {State.REACHED, State.STOPPED}, 3.0)
    assert ctrl.state == State.REACHED


def test_stale_state_gives_error_and_no_command(sim: HapticSimulator,
                                                ctrl: CartesianImpedanceController) -> None:
    ctrl.set_target(*pose(sim, "zone_1", 0.0, 0.0, 0.1), now=sim.time)
    cycle(sim, ctrl, 10)
    assert ctrl.state == State.MOVING
    q, t_last = sim.joint_state()[0], sim.time
    timeout = ctrl.params.state_timeout
    assert ctrl.update(q, t_last, t_last + 0.5 * timeout) is not None
    assert ctrl.update(q, t_last, t_last + timeout + 1e-3) is None
    assert ctrl.state == State.ERROR and "stale" in ctrl.message
    assert ctrl.update(q, t_last, t_last + 1.0) is None
    with pytest.raises(ValueError, match="stale"):
        ctrl.set_target(*pose(sim, "zone_1", 0.0, 0.0, 0.1), now=t_last + 1.0)
    # Fresh states alone do not resume the old motion; a new target does.
    now = t_last + 1.0
    assert ctrl.update(q, now, now) is None and ctrl.state == State.ERROR
    ctrl.set_target(*pose(sim, "zone_1", 0.0, 0.0, 0.1), now=now)
    assert ctrl.state == State.MOVING
    assert ctrl.update(q, now, now + PERIOD) is not None
    # Non-finite measurements are an error too.
    assert ctrl.update(np.full(7, np.nan), now, now) is None and ctrl.state == State.ERROR


@pytest.mark.parametrize("pos, quat, kw, match", [
    ([2.0, 0.0, 1.0], [0, 1, 0, 0], {}, "not reachable"),
    ([0.5, 0.2, np.nan], [0, 1, 0, 0], {}, "finite"),
    ([0.5, 0.2, 0.85], [0, 1.1, 0, 0], {}, "unit"),
    ([0.5, 0.2, 0.85], [0, 0, 0, 0], {}, "unit"),
    ([0.5, 0.2], [0, 1, 0, 0], {}, "shape"),
    ([0.5, 0.2, 0.85], [0, 1, 0, 0], {"stiffness": [1e4] * 7}, "stiffness"),
    ([0.5, 0.2, 0.85], [0, 1, 0, 0], {"deviation_threshold": -0.1}, "deviation"),
])
def test_bad_targets_rejected_without_changing_state(
        sim: HapticSimulator, ctrl: CartesianImpedanceController, pos, quat, kw, match) -> None:
    goal = pose(sim, "zone_1", 0.0, 0.0, 0.1)
    ctrl.set_target(*goal, now=sim.time)
    run_until(sim, ctrl, {State.REACHED}, 3.0)
    before = (ctrl.state, ctrl.trajectory, ctrl.status().target_pos.copy())
    q_before = cycle(sim, ctrl)[0].q
    with pytest.raises(ValueError, match=match):
        ctrl.set_target(pos, quat, now=sim.time, **kw)
    assert (ctrl.state, ctrl.trajectory) == before[:2]
    np.testing.assert_array_equal(ctrl.status().target_pos, before[2])
    np.testing.assert_array_equal(cycle(sim, ctrl)[0].q, q_before)


def test_nearly_unit_quaternion_accepted_and_no_state_rejected(
        kin: Kinematics, sim: HapticSimulator) -> None:
    c = CartesianImpedanceController(kin)
    pos, quat = pose(sim, "zone_1", 0.0, 0.0, 0.1)
    with pytest.raises(ValueError, match="no joint state"):
        c.set_target(pos, quat, now=0.0)
    c.update(sim.joint_state()[0], sim.time, sim.time)
    c.set_target(pos, quat * 1.0009, now=sim.time)
    np.testing.assert_allclose(np.linalg.norm(c.trajectory.goal_quat), 1.0)


def test_stop_holds_the_measured_pose(sim: HapticSimulator,
                                      ctrl: CartesianImpedanceController) -> None:
    ctrl.set_target(*pose(sim, "zone_1", 0.5, 0.0, 0.1), now=sim.time)
    cycle(sim, ctrl, 100)
    q_meas = sim.joint_state()[0]
    assert ctrl.update(q_meas, sim.time, sim.time) is not None
    ctrl.stop("test")
    assert ctrl.state == State.STOPPED and ctrl.message == "test"
    cmd = ctrl.update(q_meas, sim.time, sim.time + PERIOD)
    np.testing.assert_array_equal(cmd.q, q_meas)


def test_force_stop_and_its_tare_run_in_the_core(sim: HapticSimulator,
                                                 ctrl: CartesianImpedanceController) -> None:
    """A probing target stops in the cycle the contact force passes its limit; the next probing
    target keeps the first tare (so it stops again at once, not re-tared in contact)."""
    down = pose(sim, "zone_1", 0.0, 0.0, 0.05)
    with pytest.raises(ValueError, match="F/T"):  # no F/T reading yet: refused, not unguarded
        ctrl.set_target(*down, now=sim.time, max_contact_force=5.0)
    assert ctrl.state == State.IDLE
    f_free = np.array([0.3, -0.2, -3.8])
    ctrl.update(sim.joint_state()[0], sim.time, sim.time, f_free)
    with pytest.raises(ValueError, match="max_contact_force"):
        ctrl.set_target(*down, now=sim.time, max_contact_force=math.nan)
    ctrl.set_target(*down, now=sim.time, max_contact_force=5.0)
    cycle(sim, ctrl, 5)
    assert ctrl.state == State.MOVING
    q = sim.joint_state()[0]
    cmd = ctrl.update(q, sim.time, sim.time, f_free + np.array([0.0, 0.0, 4.9]))
    assert cmd is not None and cmd.event is None and ctrl.state == State.MOVING
    cmd = ctrl.update(q, sim.time, sim.time, f_free + np.array([0.0, 0.0, 5.2]))
    assert ctrl.state == State.STOPPED and cmd.event.kind == "high_force"
    assert cmd.event.value == pytest.approx(5.2) and cmd.event.threshold == 5.0
    np.testing.assert_allclose(cmd.q, q)  # holds the measured pose
    ctrl.set_target(*down, now=sim.time, max_contact_force=5.0)  # same tare: stops at once
    cmd = ctrl.update(q, sim.time, sim.time, f_free + np.array([0.0, 0.0, 5.2]))
    assert ctrl.state == State.STOPPED and cmd.event.kind == "high_force"
    ctrl.set_target(*pose(sim, "zone_1", 0.0, 0.0, 0.1), now=sim.time)  # not probing: no stop
    cmd = ctrl.update(q, sim.time, sim.time, f_free + np.array([0.0, 0.0, 50.0]))
    assert ctrl.state == State.MOVING and cmd.event is None
    assert ctrl.update(q, sim.time, sim.time, [math.nan, 0.0, 0.0]) is None
    assert ctrl.state == State.ERROR and "F/T" in ctrl.message


def test_check_state_age_trips_between_cycles(sim: HapticSimulator,
                                              ctrl: CartesianImpedanceController) -> None:
    ctrl.set_target(*pose(sim, "zone_1", 0.0, 0.0, 0.1), now=sim.time)
    cycle(sim, ctrl, 3)
    t_last, timeout = sim.time - PERIOD, ctrl.params.state_timeout
    assert ctrl.check_state_age(t_last + 0.5 * timeout) and ctrl.state == State.MOVING
    assert not ctrl.check_state_age(t_last + timeout + 1e-3)
    assert ctrl.state == State.ERROR and "stale" in ctrl.message


def test_command_guard_refuses_and_times_out() -> None:
    from haptic_description.command_guard import CommandGuard

    g = CommandGuard(["a", "b"], [-1.0, -1.0], [1.0, 1.0], [10.0, 10.0], [1.0, 1.0],
                     max_step=0.1, timeout=0.5)
    assert g.check(["b", "a"], [0.05, 0.0], measured=[0.0, 0.0], now=0.0).q.tolist() == \
        [0.0, 0.05]  # names in any order
    for bad in ([0.0, 0.2], [0.0, math.nan], [0.0, 1.5], [0.0]):  # jump, NaN, range, size
        with pytest.raises(ValueError):
            g.check([], bad, now=0.1)
    for torque in ([0.0], [0.0, 1.0], [0.0, math.inf]):  # wrong size, feed-forward, inf
        with pytest.raises(ValueError, match="torque"):
            g.check([], [0.0, 0.05], torque=torque, now=0.1)
    assert g.last.tolist() == [0.0, 0.05]  # unchanged by the refusals
    assert not g.stale(0.4) and g.stale(0.6) and not g.stale(0.7)  # once, then forgotten
    assert g.last is None
    g.check([], [0.09, 0.0], measured=[0.0, 0.0], now=1.0)  # checked against measured again


def test_drivers_refuse_targets_within_the_joint_limit_margin(kin: Kinematics) -> None:
    from haptic_description.command_guard import CommandGuard
    from haptic_description.robot import default_robot

    robot = default_robot()
    margin = float(robot.robot["joint_limit_margin"])
    g = CommandGuard.for_robot(kin, robot)
    np.testing.assert_allclose(g.lower, kin.lower + margin)
    np.testing.assert_allclose(g.upper, kin.upper - margin)
    q = robot.home.copy()
    q[3] = kin.upper[3] - 0.5 * margin  # inside the MJCF range, inside the margin
    with pytest.raises(ValueError, match=r"lwr_joint_4 target .* outside its range"):
        g.check([], q, measured=q)
    assert g.last is None  # nothing accepted


def test_controller_never_sends_a_command_its_drivers_would_refuse(
        sim: HapticSimulator, ctrl: CartesianImpedanceController) -> None:
    """The controller checks its own commands with the drivers' guard: a motion that runs into
    a (here artificially narrowed) joint range ends in ERROR naming the joint, and no command
    leaves the controller after it; a target whose IK goal lies outside is refused up front."""
    cycle(sim, ctrl, 3)  # IDLE: nothing sent; the measured pose is known
    q0 = sim.joint_state()[0]
    g = ctrl.command_guard
    lower, upper = g.lower.copy(), g.upper.copy()
    # Joint 1 (base yaw) may move only 0.02 rad from here: a 10 cm sideways move needs more.
    g.lower[0], g.upper[0] = q0[0] - 0.02, q0[0] + 0.02
    pos, quat = ctrl.kin.fk(q0)
    with pytest.raises(ValueError, match=r"needs lwr_joint_1 at .* outside its accepted range"):
        ctrl.set_target(pos + np.array([0.0, 0.1, 0.0]), quat, now=sim.time)
    assert ctrl.state == State.IDLE  # refused: nothing changed
    # A target inside the narrowed range whose straight-line path leaves it is refused in
    # flight: widen the range for set_target's goal check only, then narrow it again.
    g.lower[0], g.upper[0] = lower[0], upper[0]
    ctrl.set_target(pos + np.array([0.0, 0.1, 0.0]), quat, now=sim.time)
    g.lower[0], g.upper[0] = q0[0] - 0.02, q0[0] + 0.02
    sent = [c for c in cycle(sim, ctrl, 60) if c is not None]
    assert ctrl.state == State.ERROR and "refused to send its own command" in ctrl.message
    assert "lwr_joint_1" in ctrl.message and ctrl.refused_commands == 1
    assert all(g.lower[0] <= c.q[0] <= g.upper[0] for c in sent)  # none outside was sent
    assert all(c is None for c in cycle(sim, ctrl, 5))  # ERROR: silent, the driver holds


def _swivelled(kin: Kinematics, q: np.ndarray, amount: float) -> np.ndarray:
    """q moved `amount` rad along the task's null space (the elbow swivel): same tool pose."""
    for _ in range(50):
        jac = kin.jacobian(q)
        null = np.eye(len(q)) - np.linalg.pinv(jac) @ jac
        v = null[:, 0] / np.linalg.norm(null[:, 0])
        q = q + (amount / 50) * v * np.sign(v[0])
    return q


@pytest.mark.parametrize("gain", [0.0, 1.0])
def test_posture_gain_pulls_a_drifted_elbow_back_without_moving_the_tool(
        config: WorldConfig, kin: Kinematics, gain: float) -> None:
    """The 7th degree of freedom: a collision leaves the elbow swivelled, and every motion
    starts from the measured joints; with posture_gain the swivel returns to the home
    posture's during motions while the tool follows its path (gain 0: it stays drifted)."""
    from haptic_description.robot import default_robot

    home = np.asarray(default_robot().home, dtype=float)
    sim = HapticSimulator(config)
    q_drift = _swivelled(kin, home.copy(), 0.6)
    pos0, quat0 = kin.fk(home)
    np.testing.assert_allclose(kin.fk(q_drift)[0], pos0, atol=2e-3)  # same tool position
    sim.data.qpos[sim._q_sl] = q_drift
    sim.set_command(q_drift)
    ctrl = CartesianImpedanceController(kin, {**DEFAULTS, "posture_gain": gain})
    cycle(sim, ctrl, 2)
    for dz in (0.03, 0.0, 0.03, 0.0):  # up and down 3 cm, twice (~2 s of motion)
        ctrl.set_target(pos0 + np.array([0.0, 0.0, dz]), quat0, now=sim.time)
        run_until(sim, ctrl, {State.REACHED}, 3.0)
        assert ctrl.state == State.REACHED  # the tool got there in either case
    q = sim.joint_state()[0]
    drift_before, drift_after = np.abs(q_drift - home).max(), np.abs(q - home).max()
    np.testing.assert_allclose(kin.fk(q)[0], pos0, atol=2e-3)
    if gain > 0:
        assert drift_after < 0.25 * drift_before, (drift_before, drift_after)
    else:
        assert drift_after > 0.8 * drift_before, (drift_before, drift_after)
