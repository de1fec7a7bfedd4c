"""GlanceMachine: request checks, full glances with real physics in a plain loop, fake time."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from haptic_description.kinematics import Kinematics
from haptic_glance_controller.glance_machine import (
    DEFAULTS,
    GlanceMachine,
    GlanceParams,
    GlanceRequestError,
    Outcome,
    Phase,
)
from haptic_glance_controller.impedance_control import CartesianImpedanceController
from haptic_glance_controller.impedance_control import State as CS
from haptic_glance_controller.plain_loop import LoopResult, run_glance
from haptic_sim.simulator import HapticSimulator
from haptic_sim.world import WorldConfig

MSGS = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / "haptic_msgs"


def msg_constants(path: Path) -> dict[str, int]:
    pat = re.compile(r"^\s*uint8\s+([A-Z_]+)\s*=\s*(\d+)", re.M)
    return {k: int(v) for k, v in pat.findall(path.read_text())}


def test_codes_match_the_messages() -> None:
    outcomes = msg_constants(MSGS / "action" / "ExecuteGlance.action")
    assert outcomes == {o.name: o.value for o in Outcome}
    assert msg_constants(MSGS / "msg" / "GlanceState.msg") == {p.name: p.value for p in Phase}


def test_defaults_build_the_default_params(config: WorldConfig) -> None:
    assert DEFAULTS["move_stiffness"] == config.impedance["stiffness"]  # the robot's
    assert GlanceParams.from_dict(DEFAULTS) == GlanceParams()


@pytest.fixture
def machine(config: WorldConfig) -> GlanceMachine:
    return GlanceMachine(None, config.zones)


@pytest.mark.parametrize("zone, x, phi, words", [
    ("zone_9", 0.0, 0.0, "unknown zone"),
    ("zone_1", math.nan, 0.0, "finite"),
    ("zone_1", 0.0, math.inf, "finite"),
    ("zone_1", 1.01, 0.0, "x="),
    ("zone_1", -1.5, 0.0, "x="),
    ("zone_1", 0.0, 0.31 * math.pi, "phi="),
    ("zone_1", 0.0, -0.3 * math.pi - 1e-6, "phi="),
    ("zone_1", "a", 0.0, "numbers"),
])
def test_invalid_requests_give_reasons_and_do_not_move(machine: GlanceMachine, zone, x, phi,
                                                       words) -> None:
    reason = machine.validate(zone, x, phi)
    assert reason is not None and words in reason
    with pytest.raises(GlanceRequestError) as info:
        machine.start(zone, x, phi, now=0.0)
    assert info.value.outcome == Outcome.INVALID and words in str(info.value)
    assert machine.phase == Phase.IDLE and machine.glance_id == 0 and not machine.busy
    assert machine.on_tick(1.0, CS.REACHED, 1.0, np.zeros(3)).motion is None


@pytest.mark.parametrize("x, phi", [(1.0, 0.3 * math.pi), (-1.0, -0.3 * math.pi), (0.0, 0.0)])
def test_range_ends_are_valid(machine: GlanceMachine, x: float, phi: float) -> None:
    assert machine.validate("zone_2", x, phi) is None


def test_busy_while_a_glance_runs(machine: GlanceMachine) -> None:
    req = machine.start("zone_1", 0.0, 0.0, now=0.0)
    assert machine.busy and machine.phase == Phase.TO_POS and req.label == "to_pos"
    with pytest.raises(GlanceRequestError) as info:
        machine.start("zone_1", 0.5, 0.0, now=0.1)
    assert info.value.outcome == Outcome.BUSY
    assert machine.glance_id == 1


# ---------------------------------------------------------------- fake time, no physics
def drive(machine: GlanceMachine, t: float, state: CS, dt: float = 0.004, n: int = 1,
          **kw) -> list:
    out = []
    for i in range(n):
        out.append(machine.on_tick(t + i * dt, state, **kw))
    return out


def test_to_pos_timeout_with_fake_time(machine: GlanceMachine) -> None:
    machine.start("zone_1", 0.0, 0.0, now=100.0)
    t_out = DEFAULTS["to_pos_timeout"]
    assert machine.on_tick(100.0 + t_out - 0.01, CS.MOVING).result is None
    action = machine.on_tick(100.0 + t_out + 0.01, CS.MOVING)
    assert action.stop and action.result is not None
    assert action.result.outcome == Outcome.TIMEOUT and machine.phase == Phase.FAILED
    assert action.result.to_pos_duration == pytest.approx(t_out + 0.01)
    assert [tr.state for tr in machine.history] == [Phase.TO_POS, Phase.FAILED]
    assert machine.history[-1].outcome == Outcome.TIMEOUT
    assert not machine.busy  # a new glance may start


def test_the_phase_that_decided_a_deviation_is_a_code(machine: GlanceMachine) -> None:
    """To Pos and Go Up deviations are judged on the move threshold, a Go Down one on the
    probe's: the result says which phase decided it, and nobody parses its message."""
    machine.start("zone_1", 0.0, 0.0, now=0.0)
    machine.on_tick(0.004, CS.MOVING)
    a = machine.on_tick(0.5, CS.STOPPED, deviation_event=object())
    assert a.result.outcome == Outcome.DEVIATION and a.result.decided_in == Phase.TO_POS
    f = np.array([0.0, 0.0, -3.8])
    t = enter_go_down(machine, f)
    machine.on_tick(t + 0.004, CS.MOVING, 0.1, f)
    a = machine.on_tick(t + 0.1, CS.MOVING, 0.3, f + np.array([0.0, 0.0, 2.0]))  # touch
    assert machine.phase == Phase.GO_UP
    machine.on_tick(t + 0.3, CS.MOVING, 0.0, f)
    a = machine.on_tick(t + 0.5, CS.STOPPED, 0.0, f, deviation_event=object())
    assert a.result.outcome == Outcome.DEVIATION and a.result.decided_in == Phase.GO_UP


def test_go_down_timeout_then_up_and_stale_reached_ignored(machine: GlanceMachine) -> None:
    machine = GlanceMachine({"stall_time": 60.0}, machine.zones)  # the timeout comes first
    p = machine.params
    f = np.array([0.0, 0.0, -3.8])
    machine.start("zone_1", 0.0, 0.0, now=0.0)
    # A REACHED left over from the previous motion (no MOVING seen yet) does not count...
    assert machine.on_tick(0.01, CS.REACHED, force=f).motion is None
    assert machine.phase == Phase.TO_POS
    machine.on_tick(0.02, CS.MOVING, force=f)
    machine.on_tick(1.0, CS.REACHED, force=f)  # ...a fresh one does: settle starts
    assert machine.phase == Phase.TO_POS
    action = machine.on_tick(1.0 + p.settle_time, CS.REACHED, force=f)
    assert machine.phase == Phase.GO_DOWN and action.motion.label == "descend_fast"
    assert action.motion.stiffness == p.probe_stiffness
    t0 = 1.0 + p.settle_time
    a2 = machine.on_tick(t0 + 5.0, CS.MOVING, force=f)  # past the planned fast part
    assert a2.motion is not None and a2.motion.label == "descend_slow"
    assert a2.motion.limits.max_linear_velocity == p.slow_speed
    assert a2.motion.pos[2] == pytest.approx(machine.zones["zone_1"].origin[2] + p.min_height)
    action = machine.on_tick(t0 + p.go_down_timeout + 0.01, CS.MOVING, force=f)
    assert machine.phase == Phase.GO_UP and action.motion.label == "go_up"
    assert action.motion.stiffness == p.move_stiffness
    drive(machine, t0 + 11.0, CS.MOVING)
    action = machine.on_tick(t0 + 12.0, CS.REACHED)
    assert machine.phase == Phase.DONE and action.result.outcome == Outcome.TIMEOUT
    r = action.result
    assert r.go_down_duration == pytest.approx(p.go_down_timeout + 0.01)
    assert r.total_duration == pytest.approx(r.to_pos_duration + r.go_down_duration
                                             + r.go_up_duration)


def enter_go_down(machine: GlanceMachine, f: np.ndarray) -> float:
    machine.start("zone_2", 0.2, 0.1, now=0.0)
    machine.on_tick(0.004, CS.MOVING, force=f)
    machine.on_tick(1.0, CS.REACHED, force=f)
    machine.on_tick(1.0 + machine.params.settle_time, CS.REACHED, force=f)
    assert machine.phase == Phase.GO_DOWN
    return 1.0 + machine.params.settle_time


@pytest.mark.parametrize("kind", ["tactile", "force", "deviation", "error", "bottom", "stall"])
def test_go_down_events(machine: GlanceMachine, kind: str) -> None:
    f_free = np.array([0.1, -0.2, -3.8])  # the tool weight in the sensor frame
    t = enter_go_down(machine, f_free)
    for i in range(5):  # descending, nothing yet; the tool weight is tared away
        assert machine.on_tick(t + 0.004 * (i + 1), CS.MOVING, 0.1, f_free).motion is None
    t += 0.1
    f_hit = f_free + np.array([0.0, 0.0, 16.0])
    if kind == "tactile":
        a = machine.on_tick(t, CS.MOVING, 0.3, f_free + np.array([0.0, 0.0, 2.0]))
        assert a.capture and machine.result is None
        expected = Outcome.SUCCESS
    elif kind == "force":
        a = machine.on_tick(t, CS.MOVING, 0.1, f_hit)
        expected = Outcome.HIGH_FORCE
    elif kind == "deviation":
        a = machine.on_tick(t, CS.STOPPED, 0.0, f_free, deviation_event=object())
        expected = Outcome.DEVIATION
    elif kind == "error":
        a = machine.on_tick(t, CS.ERROR, 0.0, f_free)
        assert machine.phase == Phase.FAILED and a.result.outcome == Outcome.ERROR
        assert a.result.decided_in == Phase.GO_DOWN
        return
    elif kind == "stall":
        # The slow motion is planned to end at min_height; the arm never gets there (a pad
        # resting on a slope) and nothing fires: STALLED stall_time after its planned end.
        t = max(t, machine._fast_until)  # the fast part's planned end: hand-over
        slow = machine.on_tick(t, CS.MOVING, 0.0, f_free)  # -> slow descent
        assert slow.motion is not None and slow.motion.label == "descend_slow"
        end = machine._slow_until  # the planned end (s, fake time)
        stall = machine.params.stall_time
        assert machine.on_tick(end + stall - 0.01, CS.MOVING, 0.0, f_free).motion is None
        assert machine.phase == Phase.GO_DOWN
        t = end + stall + 0.01
        a = machine.on_tick(t, CS.MOVING, 0.0, f_free)
        assert t - 1.1 < machine.params.go_down_timeout  # well before the timeout
        expected = Outcome.STALLED
    else:
        machine.on_tick(t, CS.MOVING, 0.0, f_free)  # -> slow descent (time-based hand-over)
        machine.on_tick(t + 4.0, CS.MOVING, 0.0, f_free)
        t += 4.5
        a = machine.on_tick(t, CS.REACHED, 0.0, f_free)
        expected = Outcome.NO_CONTACT
    assert machine.phase == Phase.GO_UP and a.motion.label == "go_up"
    assert not a.capture or kind == "tactile"
    # Go Up finishes on REACHED (after MOVING was seen).
    machine.on_tick(t + 0.5, CS.MOVING, 0.0, f_free)
    done = machine.on_tick(t + 1.0, CS.REACHED, 0.0, f_free)
    assert done.result.outcome == expected and machine.phase == Phase.DONE
    assert done.result.decided_in == Phase.GO_DOWN  # a code: the probe's threshold applies
    assert done.result.event_tick is not None and done.result.event_tick >= 5
    if kind == "force":
        assert done.result.event_force == pytest.approx(16.0)
        assert done.result.peak_force == pytest.approx(16.0)


def test_abort(machine: GlanceMachine) -> None:
    machine.start("zone_1", 0.0, 0.0, now=0.0)
    a = machine.abort(0.5, Outcome.ERROR, "joint states lost")
    assert a.stop and a.result.outcome == Outcome.ERROR and machine.phase == Phase.FAILED
    assert a.result.message == "joint states lost"


# ---------------------------------------------------------------- real physics
@pytest.fixture(scope="module")
def rig(config: WorldConfig, kin: Kinematics):
    sim = HapticSimulator(config, seed=0)
    return sim, CartesianImpedanceController(kin), GlanceMachine(None, config.zones)


def glance(rig, zone: str, x: float, phi: float, obj: str | None = "cuboid",
           machine: GlanceMachine | None = None, **kw) -> LoopResult:
    sim, ctrl, m = rig
    sim.place_object(obj, zone)
    return run_glance(sim, ctrl, machine or m, zone, x, phi, **kw)


@pytest.fixture(scope="module")
def successes(rig) -> list[LoopResult]:
    """Consecutive glances on the cuboid (each starts where the last one ended)."""
    return [glance(rig, "zone_1", x, phi)
            for x, phi in [(0.0, 0.0), (0.3, 0.1 * np.pi), (-0.4, -0.15 * np.pi),
                           (0.5, 0.2 * np.pi), (-0.2, 0.0)]]


def test_glance_on_cuboid_succeeds_with_low_force(successes: list[LoopResult]) -> None:
    forces = []
    for r in successes:
        res = r.result
        assert res.outcome == Outcome.SUCCESS, res.message
        assert r.image is not None and r.image.shape == (16, 16)
        assert r.image.max() >= DEFAULTS["pressure_threshold"]
        assert res.event_tactile_max == pytest.approx(float(r.image.max()))
        assert res.event_force < 4.0 and res.peak_force < 5.0
        assert r.peak_ft_contact < 5.0
        assert res.to_pos_duration > 0 and res.go_down_duration > 0 and res.go_up_duration > 0
        assert res.total_duration == pytest.approx(r.sim_time, abs=0.01)
        forces.append(res.event_force)
    assert np.median(forces) < 2.5
    flat = successes[0]
    assert (flat.image >= 0.5 * flat.image.max()).mean() > 0.9  # the top face: full image


def test_one_cycle_command_lag_glances_alike(rig) -> None:
    """The glance graph's schedule (sim lockstep_lag 1: a command applies from the cycle after
    the state it answers, as on FRI): the same outcome, a tactile event at low force."""
    r = glance(rig, "zone_1", 0.0, 0.0, command_lag=1)
    assert r.result.outcome == Outcome.SUCCESS, r.result.message
    assert r.result.event_force < 4.0 and r.result.peak_force < 5.0
    with pytest.raises(ValueError, match="command_lag"):
        glance(rig, "zone_1", 0.0, 0.0, command_lag=2)


def test_glance_returns_to_the_pose_above(rig, successes: list[LoopResult]) -> None:
    sim, _, m = rig
    assert [tr.state for tr in m.history] == [Phase.TO_POS, Phase.GO_DOWN, Phase.GO_UP,
                                              Phase.DONE]
    above = m.result.sensor_pose_above[:3, 3]
    assert np.linalg.norm(sim.sensor_pose()[0] - above) < 1.5e-3


def test_tilted_glance_on_an_edge_gives_a_line(rig) -> None:
    r = glance(rig, "zone_1", 0.5, 0.2 * np.pi)
    assert r.result.outcome == Outcome.SUCCESS
    img = r.image
    cols = np.nonzero(img.max(axis=0) >= 0.3 * img.max())[0]
    assert len(cols) <= 2
    assert (img[:, cols].max(axis=1) > 0.3 * img.max()).sum() >= 15


@pytest.mark.parametrize("x, phi", [(-0.15, -0.25 * np.pi), (0.0, 0.3 * np.pi)])
def test_housing_hits_first(rig, x: float, phi: float) -> None:
    """Tilted pads whose housing corner meets the cuboid before the pad does."""
    r = glance(rig, "zone_1", x, phi)
    res = r.result
    assert res.outcome in (Outcome.HIGH_FORCE, Outcome.DEVIATION), res.message
    assert r.image is None  # nothing captured
    assert r.peak_ft_contact <= 1.2 * DEFAULTS["max_force"]
    assert res.peak_force <= 1.2 * DEFAULTS["max_force"]
    assert rig[2].phase == Phase.DONE  # and it went back up


def test_the_housing_rim_on_the_prism_ridge_ends_the_descent_as_a_housing_contact(rig) -> None:
    """The prism's ridge at x = 0.75 holds the level pad's housing rim: no taxel fires. The
    force passes housing_force long before max_force or the deviation threshold: HIGH_FORCE
    ("housing contact") at once, under the 1.2 x max_force bound, and the arm goes back up."""
    r = glance(rig, "zone_1", 0.75, 0.0, obj="prism")
    res = r.result
    assert res.outcome == Outcome.HIGH_FORCE and res.message.startswith("housing contact"), \
        res.message
    assert r.image is None
    assert DEFAULTS["housing_force"] <= res.event_force < DEFAULTS["max_force"]
    assert r.peak_ft_contact <= 1.2 * DEFAULTS["max_force"]
    assert res.go_down_duration < 3.0
    assert rig[2].phase == Phase.DONE


def test_a_descent_stalled_on_a_slope_ends_stalled_not_timeout(rig, config: WorldConfig) -> None:
    """Without the housing stop the ridge holds the rim: the force stays under max_force and
    the soft arm's lag under the deviation threshold. The descent ends STALLED a second after
    it was planned to reach the bottom (it waited the whole 10 s go_down_timeout before), and
    the arm goes back up."""
    m = GlanceMachine({"housing_force": 1000.0}, config.zones)
    r = glance(rig, "zone_1", 0.75, 0.0, obj="prism", machine=m)
    res = r.result
    assert res.outcome == Outcome.STALLED, res.message
    assert r.image is None and res.peak_force < DEFAULTS["max_force"]
    assert res.go_down_duration < DEFAULTS["go_down_timeout"] / 2
    assert m.phase == Phase.DONE


def test_no_contact_above_an_empty_zone(rig, config: WorldConfig) -> None:
    m = GlanceMachine({"min_height": 0.02}, config.zones)
    r = glance(rig, "zone_2", 0.0, 0.0, obj=None, machine=m)
    assert r.result.outcome == Outcome.NO_CONTACT and r.image is None
    assert r.peak_ft_contact < 1.0


def test_timeout_with_a_fast_fake_clock(rig, config: WorldConfig) -> None:
    """The machine's clock runs 10x faster than the robot: To Pos times out, the arm stops."""
    m = GlanceMachine(None, config.zones)
    r = glance(rig, "zone_2", 0.3, 0.0, machine=m, clock=lambda t: 10.0 * t)
    assert r.result.outcome == Outcome.TIMEOUT and m.phase == Phase.FAILED
    assert r.sim_time < DEFAULTS["to_pos_timeout"] / 10 + 0.05
    assert rig[1].state == CS.STOPPED


def to_go_down(machine: GlanceMachine, f: np.ndarray) -> float:
    """Start a glance and tick it into Go Down (fake time); returns the time of Go Down."""
    p = machine.params
    machine.start("zone_1", 0.0, 0.0, now=0.0)
    machine.on_tick(0.02, CS.MOVING, force=f)
    machine.on_tick(1.0, CS.REACHED, force=f)
    machine.on_tick(1.0 + p.settle_time, CS.REACHED, force=f)
    assert machine.phase == Phase.GO_DOWN
    return 1.0 + p.settle_time


def test_a_cancel_goes_up_and_ends_canceled(machine: GlanceMachine) -> None:
    f = np.array([0.0, 0.0, -3.8])
    t = to_go_down(machine, f)
    action = machine.cancel(t + 0.5)
    assert machine.phase == Phase.GO_UP and action.motion.label == "go_up"
    machine.on_tick(t + 0.6, CS.MOVING, force=f)
    done = machine.on_tick(t + 2.0, CS.REACHED, force=f)
    assert machine.phase == Phase.DONE and done.result.outcome == Outcome.CANCELED
    assert "GO_DOWN" in done.result.message
    assert not machine.cancel(t + 3.0).motion  # nothing running: nothing to cancel


def test_the_machine_filters_late_controller_reports(machine: GlanceMachine) -> None:
    """Acknowledgement: a REACHED that reports an older target does not end the phase; a late
    HIGH_FORCE report of the stop that ended Go Down does not end Go Up."""
    f = np.array([0.0, 0.0, -3.8])
    t = to_go_down(machine, f)
    sent = machine.on_tick(t + 0.01, CS.MOVING, force=f, tactile_max=0.3).motion  # SUCCESS
    assert machine.phase == Phase.GO_UP and sent.label == "go_up"
    stop = type("Stop", (), {"kind": "high_force", "value": 16.0, "threshold": 15.0})()
    a = machine.on_tick(t + 0.2, CS.MOVING, force=f, deviation_event=stop)
    assert a.result is None and machine.phase == Phase.GO_UP
    old_target = sent.pos + np.array([0.0, 0.0, -0.05])
    assert machine.on_tick(t + 1.0, CS.REACHED, force=f,
                           controller_target=old_target).result is None
    done = machine.on_tick(t + 1.1, CS.REACHED, force=f, controller_target=sent.pos)
    assert done.result.outcome == Outcome.SUCCESS
