"""Fail safe under faults: faults injected into the real graph (sim in lockstep,
Cartesian controller, glance controller, HAM agent as processes; tests/reliability/faults.py).

Each node in turn is SIGKILLed or SIGSTOPped mid-glance (the glance in Go Down) or
mid-identification (its first glance in Go Down); the driver is reset mid-glance and between
glances. Required, asserted per case: the surviving nodes report a clear error naming what was
lost, raised by the check meant to catch it (its message says which) and within REPORT_BOUND_S
wall of the fault (measured from just before the signal or request; every fallback deadline is
longer), nothing hangs (every wait is bounded), the arm holds, and after the lost node is back
(restarted, SIGCONT) the next glance or identification succeeds. How fast the error arrives is
measured, not asserted (DEVELOPERS.md: speed by measurement, not timed assertions): each case
prints it against ERROR_GOAL_S, the 2 s goal (typically ~1 s: the 1 s watchdogs; a
loaded CI machine once delivered an abort 2.2 s after the fault).

- driver (sim) lost: the controller's ControllerState ERROR "joint state stale ... driver
  lost?" and the glance's ERROR naming it; no command after the controller's ERROR, the joints
  stay put (SETTLE_RAD: what was in flight);
- Cartesian controller lost: the glance's ERROR "Cartesian controller lost"; a lockstep driver
  holds; no joint target after the error moves off the pose at the fault (HOLD_RAD);
- glance controller lost: identify_object aborts "lost the glance controller"; the Cartesian
  controller ends the motion it was given (its own force/deviation stops) and holds it;
- agent lost: the glance it asked for runs to its end and nothing new is commanded; SIGCONT:
  the identification it was running completes;
- sim/reset mid-glance: ERROR "driver restarted during the glance", the arm held where the
  reset put it; right before a glance: the glance succeeds (it used to fail).

Each case prints its fault -> error times (`FAULT ...` lines, shown with or without -s; with
HAPTIC_RELIABILITY_OUT set they also go to faults.json there). One graph serves every case
(each ends with the graph working again, which is what it checks; a failed one is repaired for
the next); `make test` runs the quick set, HAPTIC_FULL_RELIABILITY=1 the whole matrix.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from faults import AGENT, CTRL, GLANCE, SIM, FaultStack
from ham_learning.paths import default_models_dir
from haptic_bringup.graph_harness import DDS_UDP_ONLY, RosGraph
from haptic_common.messages import to_seconds
from haptic_common.zones import ZoneConfig
from haptic_glance_controller.glance_machine import (
    STOP_REQUESTED,
    GlanceMachine,
    GlanceRequestError,
    Outcome,
    Phase,
)
from haptic_msgs.action import ExecuteGlance, IdentifyObject
from haptic_msgs.msg import ContactEvent, ControllerState, GlanceState

FULL = os.environ.get("HAPTIC_FULL_RELIABILITY") == "1"
ERROR_GOAL_S = 2.0  # a lost node is reported within 2 s wall (measured, printed)
# s wall: the asserted bound on fault -> reported error. The watchdogs fire at 1 s, and a lost
# DDS sample is repaired at the next heartbeat (up to 3 s later: seen 3.47 s); the next slower
# deadline (go_down_timeout 10 s, glance_timeout 60 s) would mean the watchdog missed it
REPORT_BOUND_S = 8.0
HOLD_RAD = 0.01  # rad: the most a joint target commanded after a fault may differ from the
# measured pose at the fault (a hold)
# rad: the most a joint may move after a fault: a descending arm (15 cm/s, ~0.005 rad per
# 8 ms cycle) runs on for the cycle or two in flight, then stops; a resumed motion would
# move ~0.3 rad per second
SETTLE_RAD = 0.03
R = ExecuteGlance.Result
CS = ControllerState
GLANCES = 2  # per identification (the shipped ham_g02 model)
TIMES: dict[str, dict[str, float | None]] = {}  # case -> measured seconds

pytestmark = pytest.mark.skipif(not (default_models_dir() / f"ham_g{GLANCES:02d}.pt").is_file(),
                                reason="no shipped models (make models)")


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    # UDP, not shared memory: after a SIGSTOP/SIGCONT or a SIGKILL and restart on Fast DDS's
    # SHM transport the node sometimes never heard again (3 of 26 runs on 2026-12-21: a
    # resumed glance controller accepted no goal for 60 s; a restarted controller's state did
    # not reach the glance controller); over UDP 20 of 20 passed (docs/reliability.md)
    g = RosGraph(tmp_path_factory.mktemp("faults") / "logs", env=DDS_UDP_ONLY)
    s = None
    try:
        s = FaultStack(g)
        s.place("cuboid")
        yield s
    finally:
        if s is not None:
            s.resume_all()
        g.close()
        out = os.environ.get("HAPTIC_RELIABILITY_OUT")
        if out and TIMES:
            os.makedirs(out, exist_ok=True)
            with open(os.path.join(out, "faults.json"), "w") as f:
                json.dump({"error_goal_s": ERROR_GOAL_S, "report_bound_s": REPORT_BOUND_S,
                           "cases": TIMES}, f, indent=1)


@pytest.fixture(autouse=True)
def _restore(request):
    """A failed case must not leave a node stopped or dead for the next one."""
    yield
    if "stack" in request.fixturenames:
        request.getfixturevalue("stack").restore()


def report(capsys, case: str, **seconds: float | None) -> None:
    """Print (and keep for faults.json) a case's times; a fault -> error time (`*_error`,
    `*_abort`) over ERROR_GOAL_S is flagged, not failed."""
    TIMES[case] = dict(seconds)
    parts = []
    for k, v in seconds.items():
        over = v is not None and k.endswith(("_error", "_abort")) and v > ERROR_GOAL_S
        parts.append(f"{k} n/a" if v is None else
                     f"{k} {v:.2f} s" + (f" (over the {ERROR_GOAL_S:g} s goal)" if over else ""))
    with capsys.disabled():
        print(f"\nFAULT {case}: " + ", ".join(parts))


def _assert_next_glance_succeeds(stack: FaultStack) -> None:
    res = stack.glance_now(0.0, 0.0)
    assert res.outcome == R.SUCCESS, res.message


def _identify(stack: FaultStack, timeout: float = 120.0):
    res, status, _ = stack.result_timed(stack.send_identify(GLANCES), timeout)
    return res, status


def _since_rewind(rec, t: float) -> list:
    """The messages of one recorder from the first after `t` whose stamp went back (a driver
    restart) on: one publisher's messages arrive in order, so those before are from the old
    clock."""
    items = rec.items
    start = max(0, next((i for i, (w, _) in enumerate(items) if w > t), len(items)) - 1)
    msgs = [m for _, m in items[start:]]
    for i in range(1, len(msgs)):
        if to_seconds(msgs[i].header.stamp) < to_seconds(msgs[i - 1].header.stamp):
            return msgs[i:]
    return []


# ------------------------------------------------------------------ sim/reset
def test_a_glance_started_right_after_a_reset_succeeds(stack, capsys):
    """Glance, sim/reset, glance: the reset's rewound stamps may race the second goal; the
    glance controller re-syncs on the new clock instead of ending ERROR "driver restarted"."""
    assert stack.glance_now(0.2, 0.0).outcome == R.SUCCESS
    extra = []
    for i in range(5 if FULL else 2):
        stack.reset()
        t = time.monotonic()
        res = stack.glance_now(0.0 if i % 2 == 0 else 0.2, 0.0)
        extra.append(time.monotonic() - t)
        assert res.outcome == R.SUCCESS, f"glance {i + 1} after a reset: {res.message}"
    report(capsys, "reset between glances", **{f"glance{i + 1}_wall": w
                                                for i, w in enumerate(extra)})


def test_a_reset_mid_glance_ends_it_error_and_the_next_glance_succeeds(stack, capsys):
    since = time.monotonic()
    handle = stack.send_glance(0.0, 0.0)
    stack.wait_phase(GlanceState.GO_DOWN, since)
    t = time.monotonic()
    answer = stack.reset_async()
    res, status, t_res = stack.result_timed(handle, 10)
    assert res.outcome == R.ERROR and status == GoalStatus.STATUS_ABORTED, res.message
    assert "driver restarted during the glance" in res.message
    assert t_res - t < REPORT_BOUND_S
    stack.g.spin_until(answer.done, 10, "the reset answer")
    # the arm holds where the reset put it: every joint state and command from then on is at
    # the first state on the new clock
    stack.settle(0.5)
    states = _since_rewind(stack.joints, t)
    assert states, "no joint state on the reset clock"
    q_reset = np.array(states[0].position)
    moved = max(float(np.abs(np.array(m.position) - q_reset).max()) for m in states)
    cmds = _since_rewind(stack.commands, t)
    held = max((float(np.abs(np.array(c.position) - q_reset).max()) for c in cmds), default=0.0)
    assert moved < HOLD_RAD and held < HOLD_RAD, (moved, held)
    report(capsys, "sim/reset mid-glance", glance_error=t_res - t)
    _assert_next_glance_succeeds(stack)


# ------------------------------------------------------------------ mid-glance faults
MID_GLANCE = [(SIM, "stop"), (CTRL, "kill")] + ([(SIM, "kill"), (CTRL, "stop")] if FULL else [])


@pytest.mark.parametrize(("node", "how"), MID_GLANCE, ids=[f"{n}-{h}" for n, h in MID_GLANCE])
def test_a_node_lost_mid_glance_is_reported_the_arm_holds_and_the_graph_recovers(
        stack, capsys, node, how):
    since = time.monotonic()
    handle = stack.send_glance(0.0, 0.0)
    stack.wait_phase(GlanceState.GO_DOWN, since)
    stamp_dead = to_seconds(stack.joints.last.header.stamp)
    t = stack.kill(node) if how == "kill" else stack.pause(node)
    res, status, t_res = stack.result_timed(handle, 10)
    assert res.outcome == R.ERROR and status == GoalStatus.STATUS_ABORTED, res.message
    assert t_res - t < REPORT_BOUND_S, res.message
    times = {"glance_error": t_res - t}
    if node == SIM:
        # the controller's stale-state check names the driver, and the glance says it
        t_err, err = stack.wait_ctrl(lambda m: m.state == CS.ERROR, t, REPORT_BOUND_S,
                                    "controller ERROR")
        assert "stale" in err.message and "driver lost?" in err.message, err.message
        assert t_err - t < REPORT_BOUND_S
        assert "driver lost?" in res.message or "sensor data lost" in res.message, res.message
        times["controller_error"] = t_err - t
        t_quiet = t_err + 0.1  # from here the controller commands nothing
    else:
        assert "Cartesian controller lost" in res.message, res.message
        t_quiet = t_res  # its commands on their way at the fault have arrived by then
    stack.settle(0.5)
    # recover the node
    t_back = time.monotonic()
    if how == "stop":
        stack.resume(node)
        stack.settle(1.0)
    elif node == CTRL:
        stack.start(CTRL)
        stack.wait_controlling(t_back)
    else:  # a new driver: home pose, empty zones, its clock from 0
        stack.start(SIM)
        stack.wait_new_driver(stamp_dead)
        stack.sim_clients()
    # the arm held: no command after the fault was reported (nor after the node came back),
    # and the joints did not move off
    now = time.monotonic()
    if node == SIM and how == "kill":
        assert stack.commands.between(t_quiet, t_back) == []
    else:
        assert stack.max_command_offset(t, t_quiet) < HOLD_RAD, "motion commanded after the fault"
        assert stack.max_joint_motion(t, now) < SETTLE_RAD
    if node == SIM and how == "kill":
        stack.place("cuboid")
    report(capsys, f"{node} {how.upper()} mid-glance", **times)
    _assert_next_glance_succeeds(stack)


# ------------------------------------------------------------------ mid-identification faults
# the agent's own stop last: after it, the agent gives the glance server STALL_GRACE_S (10 s)
MID_IDENT = [(GLANCE, "stop")] + (
    [(GLANCE, "kill"), (AGENT, "kill"), (SIM, "stop"), (CTRL, "kill")] if FULL else []) \
    + [(AGENT, "stop")]


@pytest.mark.parametrize(("node", "how"), MID_IDENT, ids=[f"{n}-{h}" for n, h in MID_IDENT])
def test_a_node_lost_mid_identification_is_reported_and_the_next_identification_succeeds(
        stack, capsys, node, how):
    since = time.monotonic()
    handle = stack.send_identify(GLANCES)
    stack.wait_phase(GlanceState.GO_DOWN, since, timeout=60)
    t = stack.kill(node) if how == "kill" else stack.pause(node)
    times: dict[str, float | None] = {}
    if node == AGENT:
        # the glance it asked for runs to its end (back up at the approach height) and
        # nothing more is commanded: no new glance, no new target
        t_done = stack.wait_phase(GlanceState.DONE, t, timeout=30)
        stack.settle(1.0)
        assert stack.targets.after(t_done) == [], "a new target after the agent was lost"
        assert stack.ctrl.last.state == CS.REACHED, stack.ctrl.last.message
        times["glance_done"] = t_done - t
        if how == "stop":  # back, it finishes the identification it was running
            stack.resume(node)
            res, status, _ = stack.result_timed(handle, 120)
            assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
        else:
            stack.start(AGENT)
            stack.identify = stack.g.action_client(IdentifyObject, "identify_object",
                                                   timeout=90)
        report(capsys, f"{node} {how.upper()} mid-identification", **times)
    else:
        res, status, t_res = stack.result_timed(handle, 10)
        assert not res.success and status == GoalStatus.STATUS_ABORTED, res.message
        assert t_res - t < REPORT_BOUND_S, res.message
        times["identify_abort"] = t_res - t
        if node == GLANCE:
            assert "lost the glance controller" in res.message, res.message
            # the controller ends the motion it was given (its own force / deviation stops
            # end a descent) and holds: the same joint targets, cycle after cycle
            stack.settle(0.3)  # the last target it sent has arrived
            goal = stack.targets.last.pose.pose.position

            def holds(m) -> bool:
                p = m.target_pose.position
                return m.state in (CS.REACHED, CS.STOPPED) and max(
                    abs(p.x - goal.x), abs(p.y - goal.y), abs(p.z - goal.z)) < 1e-6

            t_hold, held = stack.wait_ctrl(holds, t, 15, "the controller to end its last motion")
            stack.settle(0.6)
            hold = [np.array(c.position) for c in stack.commands.after(t_hold + 0.1)]
            assert hold and max(float(np.abs(q - hold[0]).max()) for q in hold) < 1e-6
            assert stack.targets.after(t + 0.5) == [], "a target after the glance node was lost"
            times["controller_holds"] = t_hold - t
            with capsys.disabled():
                print(f"\n  controller, with no glance controller: {held.message or 'REACHED'}")
        elif node == SIM:
            assert "driver lost?" in res.message or "sensor data lost" in res.message, \
                res.message
        else:
            assert "Cartesian controller lost" in res.message, res.message
        if node in (SIM, CTRL):
            stack.settle(0.5)
            assert stack.max_command_offset(t, t + 0.7) < HOLD_RAD, \
                "motion commanded after the fault"
            assert stack.max_joint_motion(t, time.monotonic()) < SETTLE_RAD
        if how == "stop":
            stack.resume(node)
        else:
            t_back = time.monotonic()
            stack.start(node)
            if node == CTRL:
                stack.wait_controlling(t_back)
            if node == GLANCE:
                stack.glance = stack.g.action_client(ExecuteGlance, "execute_glance", 60)
        report(capsys, f"{node} {how.upper()} mid-identification", **times)
    res, status = _identify(stack)
    assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
    assert len(res.outcomes) == GLANCES


# ------------------------------------------------------------------ the glance's own events
PROBE_DEVIATION = 0.003  # m: the soft descent lags its command by more: a DEVIATION stop


def test_the_glance_deviation_event_carries_the_deviation_in_metres(stack):
    """ContactEvent DEVIATION's value is the tool deviation in m (ContactEvent.msg); the glance
    node used to publish its contact force in N there (and stamp it at the glance's end). Last:
    it leaves the glance node with a tight probe_deviation_threshold."""
    # a clean stop, not SIGKILL: a killed Fast DDS participant's shared-memory segments can keep
    # a restarted server unmatched for minutes (eProsima/Fast-DDS#5053; the kill cases above
    # cover killing, this one the event)
    stack.g.stop(GLANCE)
    stack.g.procs.pop(GLANCE).log_file.close()
    stack.start(GLANCE, overrides={"probe_deviation_threshold": PROBE_DEVIATION})
    stack.glance = stack.g.action_client(ExecuteGlance, "execute_glance", 60)
    events = []
    stack.g.node.create_subscription(ContactEvent, "contact_events", events.append, 10)
    stack.settle(1.0)  # the new subscription matched
    since = time.monotonic()
    res = stack.glance_now(0.0, 0.0)
    assert res.outcome == R.DEVIATION, res.message
    ended = stack.wait_phase(GlanceState.DONE, since, 10)
    done = stack.glance_states.first_after(ended - 1e-9, lambda m: m.state == GlanceState.DONE)[1]
    stack.g.spin_until(lambda: any(e.source == GLANCE for e in events), 5, "the glance's event")
    own = [e for e in events if e.source == GLANCE]
    ctrl = [e for e in events if e.source == CTRL and e.type == ContactEvent.DEVIATION]
    assert len(own) == 1 and len(ctrl) == 1, events
    ev = own[0]
    assert ev.type == ContactEvent.DEVIATION
    assert ev.value == pytest.approx(ctrl[0].value) and PROBE_DEVIATION < ev.value < 0.05
    assert ev.threshold == pytest.approx(PROBE_DEVIATION)
    # stamped at the tick that ended Go Down (after the controller's stop), not at the end
    assert to_seconds(ctrl[0].header.stamp) <= to_seconds(ev.header.stamp) \
        < to_seconds(done.header.stamp)


# ------------------------------------------------------------------ the machine's side (no ROS)
@pytest.fixture
def machine() -> GlanceMachine:
    return GlanceMachine(None, ZoneConfig.load(None).zones)


def test_a_glance_that_has_only_just_begun_restarts_on_a_new_driver_clock(machine):
    first = machine.start("zone_1", 0.3, 0.1, now=12.0)
    assert machine.can_restart(12.05, window=0.1) and not machine.can_restart(12.2, 0.1)
    again = machine.restart(0.008)  # the driver's clock began again
    assert machine.glance_id == 1 and machine.phase == Phase.TO_POS
    assert np.allclose(again.pos, first.pos) and again.label == "to_pos"
    # its times run on the new clock: no To Pos timeout from the old one
    assert machine.on_tick(0.1, CS.MOVING).result is None
    late = machine.on_tick(0.008 + machine.params.to_pos_timeout + 0.01, CS.MOVING)
    assert late.result.outcome == Outcome.TIMEOUT
    assert machine.result.total_duration == pytest.approx(machine.params.to_pos_timeout + 0.01)
    with pytest.raises(GlanceRequestError):
        machine.restart(0.0)  # only in To Pos


def test_a_stop_requested_by_someone_else_is_an_error_not_a_deviation(machine):
    target = machine.start("zone_1", 0.0, 0.0, now=0.0).pos
    machine.on_tick(0.01, CS.MOVING, controller_target=target)
    a = machine.on_tick(0.02, CS.STOPPED, controller_target=target,
                        controller_message=STOP_REQUESTED)
    assert a.result.outcome == Outcome.ERROR and "stopped (stop requested)" in a.result.message


def test_a_controller_error_passes_its_reason_on(machine):
    machine.start("zone_1", 0.0, 0.0, now=0.0)
    machine.on_tick(0.01, CS.MOVING)
    why = "joint state stale: 0.6 s old (timeout 0.5 s): driver lost?"
    a = machine.on_tick(0.02, CS.ERROR, controller_message=why)
    assert a.result.outcome == Outcome.ERROR and a.result.message == f"controller error: {why}"
