"""The glance node's supervision without ROS (glance_supervisor.GlanceSupervisor): driver
restarts and re-syncs, the four-way watchdog, missing inputs, controller errors, stale readings
and the event sample, each on a clock the test drives."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from haptic_common.zones import ZoneConfig
from haptic_glance_controller.glance_machine import (
    Action,
    GlanceMachine,
    GlanceParams,
    MotionRequest,
    Outcome,
    Phase,
)
from haptic_glance_controller.glance_supervisor import (
    MAX_RESYNCS,
    ControllerReport,
    GlanceSupervisor,
)
from haptic_glance_controller.impedance_control import State

WATCHDOG = 1.0
TOPICS = {"tactile": "/tactile/image", "wrench": "/ft_sensor/wrench",
          "state": "/controller/state", "pose": "/current_pose", "events": "/contact_events"}
FREE = (0.0, 0.0, -6.0)  # N: the tool weight


@dataclass
class Rig:
    """A supervisor with recording callbacks; `mono` is the wall clock the test moves."""

    sup: GlanceSupervisor
    acts: list[Action] = field(default_factory=list)
    sent: list[MotionRequest] = field(default_factory=list)
    logs: list[tuple[str, str]] = field(default_factory=list)
    mono: float = 100.0
    t: float = 5.0  # the driver's clock

    @property
    def results(self):
        return [a.result for a in self.acts if a.result is not None]

    def readings(self, ctrl: int = State.MOVING, dt: float = 0.008, image=None,
                 pose_t: float | None = None) -> None:
        """One driver cycle: wrench, controller state, pose, then the tactile image (a tick)."""
        self.t += dt
        self.mono += dt
        s = self.sup
        s.on_wrench(self.t, FREE, ("wrench", self.t))
        s.on_controller(ControllerReport(self.t, int(ctrl)), self.mono)
        s.on_pose(self.t if pose_t is None else pose_t, ("pose", self.t), self.mono)
        s.on_tactile(self.t, lambda: 0.0, image or ("image", self.t), self.mono)


@pytest.fixture
def rig() -> Rig:
    machine = GlanceMachine(GlanceParams.from_dict(None), ZoneConfig.load(None).zones)
    r = Rig(sup=None)  # type: ignore[arg-type]
    r.sup = GlanceSupervisor(machine, WATCHDOG, TOPICS, started=0.0, act=r.acts.append,
                             send=r.sent.append, log=lambda lvl, text: r.logs.append((lvl, text)))
    for _ in range(3):
        r.readings(State.IDLE)
    return r


def start(rig: Rig) -> MotionRequest:
    first = rig.sup.begin("zone_1", 0.0, 0.0, rig.mono)
    rig.readings()
    return first


def test_inputs_are_named_until_all_are_there() -> None:
    machine = GlanceMachine(GlanceParams.from_dict(None), ZoneConfig.load(None).zones)
    sup = GlanceSupervisor(machine, WATCHDOG, TOPICS, 0.0, act=lambda a: None,
                           send=lambda r: None, log=lambda lvl, t: None)
    assert "/tactile/image" in sup.missing_input(1.0, True)
    sup.on_tactile(1.0, lambda: 0.0, "img", 1.0)
    assert "/ft_sensor/wrench" in sup.missing_input(1.0, True)
    sup.on_wrench(1.0, FREE, "w")
    assert "subscribes to 'target'" in sup.missing_input(1.0, False)
    assert "/controller/state" in sup.missing_input(1.0, True)
    sup.on_controller(ControllerReport(1.0, int(State.IDLE)), 1.0)
    assert "/current_pose" in sup.missing_input(1.0, True)
    sup.on_pose(1.0, "p", 1.0)
    assert sup.missing_input(1.0, True) is None
    # silence for a watchdog period names the tactile topic again
    assert "/tactile/image" in sup.missing_input(1.0 + WATCHDOG, True)
    # a new goal waits 2 watchdog periods, or until the startup grace is over
    assert sup.input_deadline(1.0) == pytest.approx(10.0)
    assert sup.input_deadline(50.0) == pytest.approx(50.0 + 2 * WATCHDOG)


def test_a_driver_restart_mid_glance_ends_it_error(rig: Rig) -> None:
    start(rig)
    for _ in range(30):  # 0.24 s of To Pos: past the re-sync window
        rig.readings()
    rig.t = 0.5  # the clock goes back: a new driver process
    rig.readings()
    (res,) = rig.results
    assert res.outcome == Outcome.ERROR and "driver restarted during the glance" in res.message
    assert not rig.sent


def test_a_restart_as_the_glance_begins_resyncs_then_starts_to_pos_again(rig: Rig) -> None:
    first = start(rig)
    s = rig.sup
    s.on_tactile(0.008, lambda: 0.0, "img", rig.mono)  # the clock went back: a new driver
    assert not rig.results and any("re-syncing" in text for _, text in rig.logs)
    # until the controller follows, its readings stamped past the new images are stale
    s.on_controller(ControllerReport(5.0, int(State.ERROR), "from before"), rig.mono)
    s.on_tactile(0.016, lambda: 0.0, "img", rig.mono)
    assert not rig.results and not rig.sent
    rig.t = 0.016
    rig.readings()  # wrench, controller and pose on the new clock: To Pos again
    assert not rig.results and len(rig.sent) == 1
    assert rig.sent[0].pos == pytest.approx(first.pos) and s.machine.phase == Phase.TO_POS
    assert any("re-synced" in text for _, text in rig.logs)


def test_a_restart_whose_controller_never_follows_names_the_pose_topic(rig: Rig) -> None:
    start(rig)
    rig.t = 0.0
    s = rig.sup
    s.on_tactile(0.01, lambda: 0.0, "img", rig.mono)  # the new clock, but no pose, no wrench
    rig.mono += WATCHDOG + 0.05
    s.on_tactile(0.02, lambda: 0.0, "img", rig.mono)
    (res,) = rig.results
    assert res.outcome == Outcome.ERROR and "'/current_pose' on its new clock" in res.message


def test_restarts_that_keep_coming_are_a_failure(rig: Rig) -> None:
    start(rig)
    for _ in range(MAX_RESYNCS + 1):
        rig.readings()
        rig.readings()
        rig.t = 0.0  # back again, while the glance is still in its first 0.1 s
        rig.readings()
    (res,) = rig.results
    assert res.outcome == Outcome.ERROR and "restarts as it began" in res.message
    assert 1 <= len(rig.sent) <= MAX_RESYNCS  # re-synced before (a rewound pose counts too)


@pytest.mark.parametrize("silent, expected", [
    ("sensors", "sensor data lost"),
    ("controller", "Cartesian controller lost: no '/controller/state'"),
    ("clock", "the driver's clock stood still"),
])
def test_the_watchdog_names_what_fell_silent(rig: Rig, silent: str, expected: str) -> None:
    start(rig)
    s = rig.sup
    for _ in range(12):  # 1.2 s of wall time at 10 Hz
        rig.mono += 0.1
        if silent == "controller":  # the lockstep driver re-publishes its held state
            s.on_tactile(rig.t, lambda: 0.0, "img", rig.mono)
        elif silent == "clock":  # everything arrives, the driver's clock does not move
            s.on_controller(ControllerReport(rig.t, int(State.MOVING)), rig.mono)
            s.on_tactile(rig.t, lambda: 0.0, "img", rig.mono)
        else:  # a dead driver: only the controller's heartbeat
            s.on_controller(ControllerReport(rig.t, int(State.MOVING)), rig.mono)
        s.on_watchdog(rig.mono)
    (res,) = rig.results
    assert res.outcome == Outcome.ERROR and expected in res.message
    final = next(a for a in rig.acts if a.result is not None)
    # a lost controller gets no stop request: one delivered late would stop a later glance
    assert final.stop is (silent != "controller")


def test_a_stall_of_this_process_restarts_the_periods_instead_of_blaming(rig: Rig) -> None:
    start(rig)
    rig.sup.on_watchdog(rig.mono)
    rig.mono += 3 * WATCHDOG  # this process did not run
    rig.sup.on_watchdog(rig.mono)
    assert not rig.results and any("stalled" in text for _, text in rig.logs)
    rig.mono += 0.1
    rig.sup.on_watchdog(rig.mono)
    assert not rig.results


def test_a_controller_error_counts_only_after_a_healthy_state(rig: Rig) -> None:
    rig.sup.begin("zone_1", 0.0, 0.0, rig.mono)
    rig.sup.on_controller(ControllerReport(rig.t, int(State.ERROR), "stale target"), rig.mono)
    assert not rig.results  # the error the first target is about to clear
    rig.readings()
    rig.sup.on_controller(ControllerReport(rig.t, int(State.ERROR), "joint state stale"),
                          rig.mono)
    (res,) = rig.results
    assert res.outcome == Outcome.ERROR and "joint state stale" in res.message


def test_the_event_sample_takes_the_readings_stamped_closest_to_the_event(rig: Rig) -> None:
    s = rig.sup
    assert s.event_sample() == (None, None, None)
    for k in range(5):
        s.on_wrench(1.0 + k * 0.01, FREE, f"w{k}")
        s.on_pose(1.0 + k * 0.01, f"p{k}", rig.mono)
    s.captured = ("image", 1.021, "tick")
    assert s.event_sample() == ("image", "w2", "p2")


def test_cancel_and_time_out_end_a_running_glance(rig: Rig) -> None:
    start(rig)
    rig.sup.cancel()
    assert rig.sup.machine.phase == Phase.GO_UP
    limit = rig.sup.result_deadline()
    assert limit > WATCHDOG
    rig.sup.time_out(limit)
    (res,) = rig.results
    assert res.outcome == Outcome.TIMEOUT and f"{limit:g} s wall" in res.message
