"""Supervision of the glance machine over its live inputs, without ROS: driver restarts and
re-syncs, the four-way watchdog, what a glance lacks before it starts, and the event sample.

The glance node hands every reading to a GlanceSupervisor with the wall time (`mono`, a
monotonic clock) and the reading's stamp; the supervisor ticks the GlanceMachine on each
tactile image and reports what to do through three callbacks: `act(Action)` (the machine's
motion, stop request, transitions and result), `send(MotionRequest)` (To Pos again after a
re-sync) and `log(level, text)`. Messages are opaque here: the supervisor keeps them to hand
back (the event's image, pose and wrench) and reads only the plain values it is given.

Why each rule:
- Each tactile image is one tick, on its stamp (the driver's clock: sim time in simulation).
- Driver restarts (the clock goes back: a new driver process, `sim/reset`): a running glance
  ends ERROR naming the restart, but one that has only just started (To Pos, at most
  RESYNC_WINDOW of glance time: the rewound stamps raced the goal, e.g. a goal sent right after
  `sim/reset`) starts its To Pos again on the new clock once the controller has followed the
  restart too (a pose stamped on the new clock). Until it has, controller (and F/T) readings
  stamped after the newest tactile image (+ SYNC_TOLERANCE) predate the restart: ignored.
- The watchdog ends a glance with ERROR if the sensors fall silent (a dead driver also freezes
  sim time), or the Cartesian controller does (no state heartbeat: a lockstep sim then
  re-publishes its held state, so sensor data alone keeps coming), or the driver's clock stands
  still (a lockstep driver not taking the controller's commands). A glance ended for a lost
  controller sends it no stop request (one delivered late would stop a later glance). A gap
  in the watchdog's own calls (this process stalled) restarts every input's period instead.
- A controller ERROR after a healthy state of this glance ends it at once; one before it may
  be the error the first target is about to clear.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from .glance_machine import (
    Action,
    GlanceMachine,
    GlanceResult,
    MotionRequest,
    Outcome,
    Phase,
)
from .impedance_control import State as ControllerState

HISTORY = 1024  # readings of pose / wrench kept: 8 s at 125 Hz, more than a Go Up
# s of glance time: a driver restart seen this early in To Pos may predate the goal (its
# rewound stamps were still on their way); the arm has moved < 5 mm (1 m/s^2): start over.
RESYNC_WINDOW = 0.1
# s: right after a driver restart, a controller reading (stamped with the joint state it
# answers) stamped later than the newest tactile image by more than this is from before the
# restart (in one driver epoch they trail the images, at a tactile rate of 20 Hz or more)
SYNC_TOLERANCE = 0.05
MAX_RESYNCS = 3  # per glance: restarts that keep coming are a failure, not a race
# s wall: a goal waits for missing inputs 2 x the watchdog period, or until this long after
# the node started (its own subscriptions may still be in discovery: > 2 s seen on a loaded
# 2-core machine after a restart)
STARTUP_GRACE_S = 10.0
CTRL_NAMES = {int(s): s.name for s in ControllerState}


@dataclass
class Deviation:
    """A controller stop event as the machine expects it (value, threshold, kind)."""

    value: float
    threshold: float
    kind: str = "deviation"  # deviation [m] | high_force [N]


@dataclass(frozen=True)
class ControllerReport:
    """The plain values of one controller state message."""

    stamp: float
    state: int
    message: str = ""
    target: tuple[float, float, float] | None = None  # the target it is moving to
    position_deviation: float = 0.0


@dataclass(frozen=True)
class ContactReport:
    """The contact event a finished glance announces: kind tactile | high_force | deviation."""

    kind: str
    value: float
    threshold: float


def _closest(history: Sequence[tuple[float, Any]], t: float) -> Any | None:
    """The reading of `history` whose stamp is closest to `t` (None if empty)."""
    snapshot = list(history)  # one C-level copy: the io thread keeps appending
    best = min(snapshot, key=lambda sm: abs(sm[0] - t), default=None)
    return None if best is None else best[1]


class GlanceSupervisor:
    """The glance machine on live inputs; see the module docstring. Not thread-safe: the
    node calls it under one lock."""

    def __init__(self, machine: GlanceMachine, watchdog: float, topics: dict[str, str],
                 started: float, act: Callable[[Action], None],
                 send: Callable[[MotionRequest], None],
                 log: Callable[[str, str], None]) -> None:
        self.machine, self.watchdog, self.topics = machine, float(watchdog), topics
        self._act, self._send, self._log = act, send, log
        self.started = started
        self.now = 0.0  # newest tactile stamp: the glance's clock
        self.tactile_max = 0.0
        self.ctrl: ControllerReport | None = None
        self.ctrl_state = int(ControllerState.IDLE)
        self.pose: Any = None  # the newest measured tool pose (opaque)
        self.wrench: Any = None
        self._pose_t: float | None = None  # their stamps
        self._wrench_t: float | None = None
        self.poses: deque[tuple[float, Any]] = deque(maxlen=HISTORY)
        self.wrenches: deque[tuple[float, Any]] = deque(maxlen=HISTORY)
        self._force: Sequence[float] | None = None
        self._deviation: Deviation | None = None
        self._last_rx: float | None = None  # wall time of the last tactile image
        self._advanced = 0.0  # wall time the driver's clock last moved on (or a glance began)
        self._ctrl_rx: float | None = None  # wall time of the last controller state
        self._ctrl_ok = False  # a non-ERROR controller state arrived since the glance began
        self._pose_stamp: float | None = None  # newest pose stamp (rewinds)
        self._pose_rx: float | None = None  # wall time of the last pose kept
        self._resync_since: float | None = None  # wall: waiting to start To Pos again
        self._following = False  # the driver restarted; the controller has not followed yet
        self._resyncs = 0
        self._last_watchdog: float | None = None
        # (the event image or None, its stamp, the tick's own message): what a glance captured
        self.captured: tuple[Any, float, Any] | None = None
        self.event_ctrl: ControllerReport | None = None  # controller state at the event

    # ------------------------------------------------------------------ inputs
    def _stale(self, t: float) -> bool:
        """Since a driver restart, until the controller follows: stamped past the newest tactile
        image, so from before the restart (see SYNC_TOLERANCE)."""
        return self._following and t > self.now + SYNC_TOLERANCE

    def on_wrench(self, t: float, force: Sequence[float], msg: Any) -> None:
        if self._stale(t):
            return
        self.wrench, self._wrench_t, self._force = msg, t, force
        self.wrenches.append((t, msg))

    def on_pose(self, t: float, msg: Any, mono: float) -> None:
        rewound = self._pose_stamp is not None and t < self._pose_stamp
        self._pose_stamp = t
        if self._stale(t):
            return
        if rewound:  # the controller saw a driver restart (maybe before this node did)
            self.poses.clear()
            if self.machine.busy and self._resync_since is None \
                    and self.machine.can_restart(self.now, RESYNC_WINDOW):
                self._begin_resync("the Cartesian controller's clock went back", mono)
        self.pose, self._pose_t, self._pose_rx = msg, t, mono
        self._following = False  # the controller is on the driver's clock
        self.poses.append((t, msg))

    def on_controller(self, report: ControllerReport, mono: float) -> None:
        self._ctrl_rx = mono
        if self._stale(report.stamp):
            return
        self.ctrl, self.ctrl_state = report, int(report.state)
        if report.state != ControllerState.ERROR:
            self._ctrl_ok = True
            return
        if self.machine.busy and self._ctrl_ok and self._resync_since is None:
            self._log("error", f"controller error: {report.message}")
            self._act(self.machine.abort(self.now, Outcome.ERROR,
                                         f"controller error: {report.message}"))

    def on_stop_event(self, deviation: Deviation) -> None:
        """A DEVIATION or HIGH_FORCE event of the Cartesian controller."""
        self._deviation = deviation

    def on_tactile(self, t: float, read_max: Callable[[], float], msg: Any,
                   mono: float) -> None:
        """One tick of the machine on the image stamped `t` (`read_max`: its largest taxel,
        read only while a glance runs)."""
        if t < self.now:  # the driver restarted: its old readings mean nothing now
            self._on_restart(self.now, t, mono)
        self._last_rx = mono
        if t != self.now:
            self._advanced = mono
        self.now = t
        if not self.machine.busy:
            return
        if self._resync_since is not None:
            self._try_resync(mono)
            return
        ctrl = self.ctrl
        self.tactile_max = float(read_max())
        action = self.machine.on_tick(self.now, self.ctrl_state, self.tactile_max, self._force,
                                      self._deviation, None if ctrl is None else ctrl.target,
                                      "" if ctrl is None else ctrl.message)
        self._deviation = None
        stopped = any(tr.state == Phase.GO_UP for tr in action.transitions)
        if action.capture:
            self.captured = (msg, t, msg)
        elif stopped:  # a failed Go Down (force, deviation, ...): the pose and wrench of the stop
            self.captured = (None, t, msg)
        if action.capture or stopped:
            self.event_ctrl = ctrl
        self._act(action)

    def _on_restart(self, before: float, t: float, mono: float) -> None:
        """The driver's clock went back from `before` to `t`: forget what it said before; a
        running glance ends ERROR, or re-syncs if it has only just begun."""
        def newer(stamped: float | None) -> bool:
            return stamped is not None and stamped > t + SYNC_TOLERANCE

        self._following = True
        if self.wrench is not None and newer(self._wrench_t):
            self.wrench, self._force = None, None
        if self.pose is not None and newer(self._pose_t):
            self.pose = None
        if self.ctrl is not None and newer(self.ctrl.stamp):
            self.ctrl, self.ctrl_state = None, int(ControllerState.IDLE)
        self.poses.clear()
        self.wrenches.clear()
        self._deviation = None
        if not self.machine.busy:
            self._log("warning", f"the driver's clock went back ({before:.3f} -> {t:.3f} s): "
                                 "driver restarted")
        elif self._resync_since is not None or self.machine.can_restart(before, RESYNC_WINDOW):
            self._begin_resync(f"the driver's clock went back ({before:.3f} -> {t:.3f} s)", mono)
        else:
            why = (f"driver restarted during the glance (its clock went back from "
                   f"{before:.3f} s to {t:.3f} s)")
            self._log("error", why)
            self._act(self.machine.abort(before, Outcome.ERROR, why))

    def _begin_resync(self, why: str, mono: float) -> None:
        """The glance has only just begun and the driver restarted: hold it until the
        controller follows, then start its To Pos again."""
        self._resyncs += 1
        if self._resyncs > MAX_RESYNCS:
            self._resync_since = None
            self._act(self.machine.abort(self.now, Outcome.ERROR,
                                          f"driver restarted during the glance ({why}; "
                                          f"{self._resyncs} restarts as it began)"))
            return
        if self._resync_since is None:
            self._resync_since = mono
        self._log("warning", f"{why} as the glance began: re-syncing, then To Pos again")

    def _try_resync(self, mono: float) -> None:
        """Once the controller has followed the restart (a pose on the new clock) send To Pos
        again; give up after a watchdog period."""
        if self.pose is not None and self.wrench is not None:
            self._resync_since = None
            self._ctrl_ok = False
            self._advanced = mono
            self._send(self.machine.restart(self.now))
            self._log("info", f"re-synced on the driver's new clock at {self.now:.3f} s")
        elif mono - self._resync_since > self.watchdog:
            self._resync_since = None
            what = self.topics["pose" if self.pose is None else "wrench"]
            self._act(self.machine.abort(self.now, Outcome.ERROR,
                                          f"driver restarted as the glance began, and no "
                                          f"'{what}' on its new clock for {self.watchdog:g} s"))

    def on_watchdog(self, mono: float) -> None:
        """The 10 Hz wall-clock check (see the module docstring)."""
        gap = mono - (self._last_watchdog if self._last_watchdog is not None else mono)
        self._last_watchdog = mono
        if gap > self.watchdog:  # this process did not run (stopped, starved): it cannot tell
            # who else was silent, and the io thread has yet to catch up; give every input a
            # full watchdog period from now
            self._log("warning", f"glance controller stalled for {gap:.1f} s")
            self._last_rx = self._ctrl_rx = self._advanced = mono
            if self._resync_since is not None:
                self._resync_since = mono
            return
        if not self.machine.busy:
            return
        silent_sensors = mono - (self._last_rx if self._last_rx is not None else -math.inf)
        silent_ctrl = mono - (self._ctrl_rx if self._ctrl_rx is not None else -math.inf)
        # both silent: blame the one silent longer (a lost controller leaves a lockstep
        # driver re-publishing at 10 Hz; a lost driver leaves the controller's heartbeat)
        if silent_sensors > self.watchdog and not silent_ctrl > silent_sensors:
            self._log("error", f"no tactile data for {self.watchdog:g} s: aborting")
            self._act(self.machine.abort(self.now, Outcome.ERROR,
                                          f"sensor data lost for {self.watchdog:g} s "
                                          "(driver or simulator down?)"))
        elif silent_ctrl > self.watchdog:
            why = (f"Cartesian controller lost: no '{self.topics['state']}' for "
                   f"{self.watchdog:g} s (is cartesian_impedance_controller running?)")
            self._log("error", why)
            action = self.machine.abort(self.now, Outcome.ERROR, why)
            # No stop request: it cannot act now, and one delivered when it is back (a
            # stopped process, DDS repairing the lost sample seconds later) would stop a
            # later glance. Back, it finds its state stale: ERROR, nothing sent.
            action.stop = False
            self._act(action)
        elif self._resync_since is not None:
            if mono - self._resync_since > self.watchdog:
                self._try_resync(mono)
        elif mono - self._advanced > self.watchdog:
            # Data keeps coming but the driver's clock stands still: a lockstep driver
            # re-publishing its held state while it waits for a command it takes
            ctrl = self.ctrl
            state = "no state" if ctrl is None else (
                CTRL_NAMES.get(ctrl.state, str(ctrl.state))
                + (f": {ctrl.message}" if ctrl.message else ""))
            why = (f"the driver's clock stood still for {self.watchdog:g} s at "
                   f"{self.now:.3f} s (a lockstep driver not taking the controller's "
                   f"commands?); controller {state}")
            self._log("error", why)
            self._act(self.machine.abort(self.now, Outcome.ERROR, why))

    # ------------------------------------------------------------------ a goal
    def missing_input(self, mono: float, controller_subscribed: bool,
                      target_topic: str = "target") -> str | None:
        """What a glance would lack right now (the driver's or controller's data), or None."""
        if self._last_rx is None or mono - self._last_rx >= self.watchdog:
            return (f"no data on '{self.topics['tactile']}': is the driver / simulator "
                    "running, and are its topics remapped to this name?")
        if self.wrench is None:
            return f"no data on '{self.topics['wrench']}' (F/T sensor)"
        if not controller_subscribed:
            return f"no Cartesian controller subscribes to '{target_topic}': is it running?"
        if self._ctrl_rx is None or mono - self._ctrl_rx >= self.watchdog:
            return (f"no Cartesian controller state on '{self.topics['state']}' for "
                    f"{self.watchdog:g} s: is cartesian_impedance_controller running?")
        if self.pose is None or mono - self._pose_rx >= self.watchdog:
            # a (re)started controller publishes it only once it has joint states
            return (f"no data on '{self.topics['pose']}': the Cartesian controller publishes it "
                    "once it receives joint states: does it?")
        return None

    def input_deadline(self, mono: float) -> float:
        """Until when a new goal waits for missing inputs (wall)."""
        return max(mono + 2 * self.watchdog, self.started + STARTUP_GRACE_S)

    def begin(self, zone: str, x: float, phi: float, mono: float) -> MotionRequest:
        """Start a glance (raises GlanceRequestError): its first motion, for the caller to
        send."""
        first = self.machine.start(zone, x, phi, self.now)
        self.captured, self._deviation = None, None
        self.event_ctrl, self._resync_since, self._resyncs = None, None, 0
        self._ctrl_ok = False
        self._advanced = mono
        return first

    def result_deadline(self) -> float:
        """s wall a goal may take in all: sim time may crawl, a goal never hangs forever."""
        p = self.machine.params
        return p.to_pos_timeout + p.go_down_timeout + p.go_up_timeout + 10 * self.watchdog

    def time_out(self, limit: float) -> None:
        self._act(self.machine.abort(self.now, Outcome.TIMEOUT, f"no result after {limit:g} s "
                                                                 "wall"))

    def cancel(self) -> None:
        self._act(self.machine.cancel(self.now))

    # ------------------------------------------------------------------ the event
    def event_sample(self) -> tuple[Any, Any, Any]:
        """The event's image and the wrench and pose stamped closest to it (by the end of the
        glance the controller's pose of that cycle has long arrived); Nones without an event."""
        if self.captured is None:
            return None, None, None
        image, t, _ = self.captured
        return image, _closest(self.wrenches, t), _closest(self.poses, t)

    def contact_report(self, r: GlanceResult) -> ContactReport | None:
        """The contact event a finished glance announces, if any."""
        p = self.machine.params
        if r.outcome == Outcome.HIGH_FORCE and math.isfinite(r.event_force):
            return ContactReport("high_force", r.event_force, p.max_force)
        if r.outcome == Outcome.DEVIATION:
            # a DEVIATION's value is the tool position deviation [m]: the controller's event
            # (value, threshold in m), else its state at the event
            dev = r.deviation
            if getattr(dev, "value", None) is not None:
                return ContactReport("deviation", dev.value, dev.threshold)
            if self.event_ctrl is not None:
                moving = r.decided_in in (Phase.TO_POS, Phase.GO_UP)
                thr = p.move_deviation_threshold if moving else p.probe_deviation_threshold
                return ContactReport("deviation", self.event_ctrl.position_deviation, thr)
            return None
        if r.outcome == Outcome.SUCCESS:
            return ContactReport("tactile", r.event_tactile_max, p.pressure_threshold)
        return None

