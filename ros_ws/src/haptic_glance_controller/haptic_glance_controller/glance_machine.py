"""Haptic-glance state machine (paper Fig. 3): To Pos -> Go Down -> Go Up, pure and event-driven.

No ROS, no clock: the node feeds ``on_tick`` with its own ``now`` (s), the controller state and
the latest sensor readings, and executes the returned ``Action`` (send a motion request, keep
this tick's sample as the event sample, publish transitions, answer the service).

    IDLE --start--> TO_POS      motion: pose above (x, phi) at approach_height, stiff
    TO_POS  --REACHED + settle_time--> GO_DOWN   (tare: F_free = mean force over the settle)
    GO_DOWN motion 1 (fast_speed) to h_slow = max_object_height + slow_clearance
                                              + pad_half_extent |sin phi|, then when it is
            planned to end (or REACHED) motion 2 (slow_speed) to min_height; soft stiffness.
            First event ends it:
              tactile max >= pressure_threshold     -> SUCCESS (capture this tick's sample)
              |F - F_free| >= max_force             -> HIGH_FORCE
              |F - F_free| >= housing_force         -> HIGH_FORCE ("housing contact": a load
                                                       the pad does not feel)
              controller DEVIATION (event/STOPPED)  -> DEVIATION
              REACHED at min_height                 -> NO_CONTACT
              stall_time after the slow motion's
                planned end, still no event          -> STALLED (held above min_height)
              go_down_timeout                       -> TIMEOUT
            --> GO_UP   motion: back to the pose above, stiff (starts from the measured pose)
    GO_UP   --REACHED--> DONE
    any phase: controller ERROR -> FAILED(ERROR, with its reason); controller STOPPED by a
    stop request (someone else's, or a late one) -> FAILED(ERROR); TO_POS/GO_UP timeout or
    deviation -> FAILED. A driver restart right as a glance began: ``restart`` (the node).
    DONE = the glance ran to the end (outcome SUCCESS/HIGH_FORCE/DEVIATION/NO_CONTACT/TIMEOUT of
    Go Down); FAILED = aborted (the arm is left where the controller holds it).

Why this descent profile: the first release's bare-MuJoCo probe measured the force at the tactile
event vs speed (notes: 2 cm/s -> 1.5-2.7 N, 5 cm/s -> 4-7 N, 10 cm/s -> 9-15 N), so the descent is
slow (2.5 cm/s) wherever the pad (tilted: its lowest housing corner) can meet an object, and 15
cm/s above it, braking at 1.5 m/s^2 (10 ms, 7.5 mm) before the slow zone: no object can be met
there, and the descent dominates a glance's time, which the dataset's 6724 glances pay for.

Why the housing stop (peak force <= 1.2 max_force): read at 1 kHz, the rigid housing
rim's first millisecond of contact gives ~6 N per cm/s of approach speed (19 N at 3 cm/s, 16 N at
2.5 cm/s), and a rim that slides down a slope or rests on the table at 3-6 N, under max_force,
went on until it caught an edge (up to 38 N). The pad alone reaches the tactile threshold at
2-2.5 N, so a force of housing_force before any tactile event is the housing: the glance ends
HIGH_FORCE at once. Over 150 random poses (1 kHz, plain loop) the worst peak fell from 36 N (11
above 18 N) to 15.9 N, 3 of 62 SUCCESS glances became HIGH_FORCE, and a glance took 2 % less sim
time (fewer descents pressing on until max_force or the deviation threshold).
A descent that stops on a surface without any event (the soft arm's lag under the deviation
threshold) used to wait for go_down_timeout (10 s; 340 of the first dataset's glances); it ends
STALLED stall_time after the slow motion was planned to reach min_height.

Controller reports lag a request by a few lockstep cycles in ROS, so the machine filters them:
- acknowledgement: REACHED / STOPPED count only once the controller reports the target last
  sent (``controller_target``; a zero-length move reaches at once and may never show MOVING);
- a REACHED report counts for the motion last sent only after the controller was seen MOVING, or
  ``state_latency_guard`` after sending;
- late events: the controller's HIGH_FORCE stop counts only in Go Down (a late report of the
  stop that ended Go Down must not end Go Up too).

``DEFAULTS`` below is the parameter set (the node's YAML restates it; a test keeps them equal);
heights are of the pad face centre above the zone surface.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any

import numpy as np
from haptic_common.zones import Zone, mat_to_quat, validate_glance, zone_sensor_pose
from haptic_description.robot import default_robot

from .impedance_control import State as ControllerState
from .trajectory import CartesianTrajectory, MotionLimits

DEFAULTS: dict[str, Any] = {
    "approach_height": 0.10,       # m: To Pos / Go Up height (paper: predefined level)
    "settle_time": 0.1,            # s: wait after To Pos REACHED before taring the F/T
    "fast_speed": 0.15,            # m/s: descent above the slow zone (no object reaches it)
    "slow_speed": 0.025,           # m/s: descent where contact is possible; a rigid rim's
                                   # impact grows with it (1 kHz peaks: 19 N at 3 cm/s, 16 N)
    "descent_acceleration": 1.5,   # m/s^2: 0.1 s from fast to rest (7.5 mm)
    "slow_clearance": 0.015,       # m: slow down this far above the tallest object
    "max_object_height": 0.06,     # m: tallest object (objects are 5-5.5 cm)
    "pad_half_extent": 0.048,      # m: housing half-width (tilted: corner this*sin|phi| lower)
    "min_height": -0.01,           # m: bottom of the descent (1 cm into the table: always touches)
    "pressure_threshold": 0.25,    # normalised: any taxel >= this -> tactile event (0.5 mm, ~2.5 N)
    "max_force": 15.0,             # N: |F - F_free| -> HIGH_FORCE (> the tactile trigger force)
    "housing_force": 5.0,          # N: |F - F_free| before any tactile event -> HIGH_FORCE
                                   # (housing contact: the pad alone triggers at 2-2.5 N;
                                   # >= max_force: off)
    "move_deviation_threshold": 0.03,   # m: To Pos / Go Up (free-space lag at 0.25 m/s ~11 mm)
    "probe_deviation_threshold": 0.03,  # m: Go Down (~8 N at the soft ~280 N/m pad stiffness)
    "move_linear_velocity": 0.25,  # m/s: To Pos
    "move_linear_acceleration": 1.0,  # m/s^2
    "move_angular_velocity": 2.0,  # rad/s: To Pos (1.0 and 4.0 before: To Pos 5 % longer)
    "move_angular_acceleration": 8.0,  # rad/s^2
    "lift_linear_velocity": 0.1,   # m/s: Go Up (leaves contact gently)
    "lift_linear_acceleration": 0.5,  # m/s^2: at 1.0 the pad swayed 3 mm sideways leaving contact
    # N m/rad, N m s/rad: To Pos / Go Up = the robot's default stiffness (robot.yaml, ~700 N/m
    # at the pad)
    "move_stiffness": list(default_robot().impedance.stiffness),
    # damping 1.5 x the robot's: the wrist rings less after a rotation (To Pos 1.2 -> 0.9 s)
    "move_damping": [30.0, 30.0, 15.0, 15.0, 6.0, 4.5, 2.25],
    # Go Down "soft": 0.4 x stiffness (~280 N/m), damping x sqrt(0.4) (same damping ratio)
    "probe_stiffness": [120.0, 120.0, 60.0, 60.0, 24.0, 16.0, 8.0],
    "probe_damping": [12.6, 12.6, 6.3, 6.3, 2.5, 1.9, 0.95],
    "to_pos_timeout": 6.0,         # s: longest To Pos ~2.5 s + settle
    "go_down_timeout": 10.0,       # s: longest descent 11 cm at 3 cm/s = 3.7 s
    "stall_time": 1.0,             # s: after the slow motion's planned end -> STALLED (a free
                                   # descent settles at min_height, REACHED, 0.6 s after it)
    "go_up_timeout": 4.0,          # s: <= 11 cm at 0.1 m/s + settle
    "state_latency_guard": 0.1,    # s: see module docstring
}


# The controller's STOPPED message after a controller/stop request (cartesian_controller_node)
STOP_REQUESTED = "stop requested"


class Outcome(IntEnum):
    """Glance outcome; values match haptic_msgs/ExecuteGlance."""

    SUCCESS = 0
    HIGH_FORCE = 1
    DEVIATION = 2
    NO_CONTACT = 3
    TIMEOUT = 4
    INVALID = 5
    BUSY = 6
    ERROR = 7
    CANCELED = 8
    STALLED = 9


class Phase(IntEnum):
    """Machine state; values match haptic_msgs/GlanceState."""

    IDLE = 0
    TO_POS = 1
    GO_DOWN = 2
    GO_UP = 3
    DONE = 4
    FAILED = 5


@dataclass(frozen=True)
class GlanceParams:
    """Parameters of the glance machine (see DEFAULTS for units and reasons)."""

    approach_height: float = DEFAULTS["approach_height"]
    settle_time: float = DEFAULTS["settle_time"]
    fast_speed: float = DEFAULTS["fast_speed"]
    slow_speed: float = DEFAULTS["slow_speed"]
    descent_acceleration: float = DEFAULTS["descent_acceleration"]
    slow_clearance: float = DEFAULTS["slow_clearance"]
    max_object_height: float = DEFAULTS["max_object_height"]
    pad_half_extent: float = DEFAULTS["pad_half_extent"]
    min_height: float = DEFAULTS["min_height"]
    pressure_threshold: float = DEFAULTS["pressure_threshold"]
    max_force: float = DEFAULTS["max_force"]
    housing_force: float = DEFAULTS["housing_force"]
    move_deviation_threshold: float = DEFAULTS["move_deviation_threshold"]
    probe_deviation_threshold: float = DEFAULTS["probe_deviation_threshold"]
    move_linear_velocity: float = DEFAULTS["move_linear_velocity"]
    move_linear_acceleration: float = DEFAULTS["move_linear_acceleration"]
    move_angular_velocity: float = DEFAULTS["move_angular_velocity"]
    move_angular_acceleration: float = DEFAULTS["move_angular_acceleration"]
    lift_linear_velocity: float = DEFAULTS["lift_linear_velocity"]
    lift_linear_acceleration: float = DEFAULTS["lift_linear_acceleration"]
    move_stiffness: tuple[float, ...] = tuple(DEFAULTS["move_stiffness"])
    move_damping: tuple[float, ...] = tuple(DEFAULTS["move_damping"])
    probe_stiffness: tuple[float, ...] = tuple(DEFAULTS["probe_stiffness"])
    probe_damping: tuple[float, ...] = tuple(DEFAULTS["probe_damping"])
    to_pos_timeout: float = DEFAULTS["to_pos_timeout"]
    go_down_timeout: float = DEFAULTS["go_down_timeout"]
    go_up_timeout: float = DEFAULTS["go_up_timeout"]
    stall_time: float = DEFAULTS["stall_time"]
    state_latency_guard: float = DEFAULTS["state_latency_guard"]

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (list, tuple)):
                arr = np.asarray(v, dtype=float)
                if not np.all(np.isfinite(arr)) or (f.name.endswith(("stiffness", "damping"))
                                                    and (arr < 0).any()):
                    raise ValueError(f"{f.name} must be finite (gains >= 0), got {list(v)}")
                object.__setattr__(self, f.name, tuple(arr.tolist()))
                continue
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite, got {v}")
            if f.name not in ("min_height", "settle_time") and v <= 0.0:
                raise ValueError(f"{f.name} must be > 0, got {v}")
            object.__setattr__(self, f.name, v)
        if self.settle_time < 0.0:
            raise ValueError(f"settle_time must be >= 0, got {self.settle_time}")
        if self.min_height >= self.approach_height:
            raise ValueError("min_height must be below approach_height")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> GlanceParams:
        d = dict(d or {})
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown glance parameters: {sorted(unknown)}")
        return cls(**d)

    def move_limits(self) -> MotionLimits:
        return MotionLimits(self.move_linear_velocity, self.move_linear_acceleration,
                            self.move_angular_velocity, self.move_angular_acceleration)

    def descent_limits(self, speed: float) -> MotionLimits:
        # The orientation is held during the descent; the angular bounds only absorb the
        # sub-mrad difference between the measured start and the target.
        return MotionLimits(speed, self.descent_acceleration, self.move_angular_velocity,
                            self.move_angular_acceleration)

    def lift_limits(self) -> MotionLimits:
        return MotionLimits(self.lift_linear_velocity, self.lift_linear_acceleration,
                            self.move_angular_velocity, self.move_angular_acceleration)


@dataclass(frozen=True)
class MotionRequest:
    """A Cartesian target for the controller (haptic_msgs/CartesianTarget), world frame."""

    pos: np.ndarray
    quat: np.ndarray  # (w, x, y, z)
    limits: MotionLimits
    stiffness: tuple[float, ...]
    damping: tuple[float, ...]
    deviation_threshold: float
    label: str  # to_pos | descend_fast | descend_slow | go_up
    max_contact_force: float = 0.0  # N: the controller's own force stop (0 = off); Go Down only


@dataclass(frozen=True)
class Transition:
    """One state change (haptic_msgs/GlanceState); outcome is None until DONE/FAILED."""

    glance_id: int
    time: float
    previous: Phase
    state: Phase
    outcome: Outcome | None
    message: str


@dataclass
class GlanceResult:
    """What the service answers; the node adds the image/pose/wrench it kept at ``capture``."""

    glance_id: int
    zone: str
    x: float
    phi: float
    outcome: Outcome
    message: str
    event_time: float | None  # `now` of the tick that ended Go Down (s)
    event_tick: int | None  # index of that tick within Go Down (0 = first tick)
    event_force: float  # |F - F_free| at the event (N)
    event_tactile_max: float  # max taxel at the event
    peak_force: float  # max |F - F_free| over Go Down and Go Up (N)
    to_pos_duration: float  # s, from the `now` values given
    go_down_duration: float
    go_up_duration: float
    total_duration: float
    sensor_pose_above: np.ndarray  # 4x4 world pose of the sensor at the approach height
    deviation: Any = None  # the controller's DeviationEvent, if that ended Go Down
    # the phase that decided the outcome: GO_DOWN for a contact event (or a deviation there),
    # the phase of a failure or a cancel otherwise (a code, so no one matches message text)
    decided_in: Phase = Phase.IDLE


@dataclass
class Action:
    """What the node does after a tick."""

    motion: MotionRequest | None = None  # send this target (replaces the running motion)
    capture: bool = False  # this tick's sample (image, pose, wrench) is the event sample
    stop: bool = False  # tell the controller to stop and hold (aborts)
    transitions: list[Transition] = field(default_factory=list)
    result: GlanceResult | None = None  # set on the tick the glance finished


class GlanceRequestError(ValueError):
    """A start() rejected before any motion; ``outcome`` is INVALID or BUSY."""

    def __init__(self, outcome: Outcome, message: str) -> None:
        super().__init__(message)
        self.outcome = outcome


class GlanceMachine:
    """One glance at a time; ``zones``: name -> zone frame (haptic_common.zones.Zone)."""

    def __init__(self, params: GlanceParams | Mapping[str, Any] | None,
                 zones: Mapping[str, Zone]) -> None:
        self.params = params if isinstance(params, GlanceParams) \
            else GlanceParams.from_dict(params)
        self.zones = dict(zones)
        self.phase = Phase.IDLE
        self.glance_id = 0
        self.history: list[Transition] = []  # transitions of the current/last glance
        self.result: GlanceResult | None = None
        self.contact_force = 0.0  # |F - F_free| of the last tick (N), 0 before the tare

    @property
    def busy(self) -> bool:
        return self.phase in (Phase.TO_POS, Phase.GO_DOWN, Phase.GO_UP)

    # ------------------------------------------------------------------ requests
    def validate(self, zone: str, x: float, phi: float) -> str | None:
        """Why (zone, x, phi) is not a valid glance (the pose space of haptic_common.zones)."""
        return validate_glance(self.zones, zone, x, phi)

    def start(self, zone: str, x: float, phi: float, now: float) -> MotionRequest:
        """Accept a glance and return its first motion (To Pos); raises GlanceRequestError."""
        if self.busy:
            raise GlanceRequestError(Outcome.BUSY, f"glance {self.glance_id} is running")
        reason = self.validate(zone, x, phi)
        if reason is not None:
            raise GlanceRequestError(Outcome.INVALID, reason)
        p = self.params
        self.glance_id += 1
        self.zone, self.x, self.phi = zone, float(x), float(phi)
        self.history = []
        self.result = None
        self._above = zone_sensor_pose(self.zones[zone], self.x, self.phi, p.approach_height)
        self._quat = mat_to_quat(self._above[:3, :3])
        self._h_slow = (p.max_object_height + p.slow_clearance
                        + p.pad_half_extent * abs(math.sin(self.phi)))
        self._t_start = float(now)
        self._t_phase: dict[Phase, float] = {}
        self._t_end: dict[Phase, float] = {}
        self._outcome: Outcome | None = None
        self._decided_in = Phase.IDLE
        self._message = ""
        self._event_time: float | None = None
        self._event_tick: int | None = None
        self._event_force = 0.0
        self._event_tactile = 0.0
        self._deviation: Any = None
        self._peak = 0.0
        self.contact_force = 0.0
        self._f_free: np.ndarray | None = None
        self._down_ticks = 0
        self._settle_until: float | None = None
        self._stage: str | None = None
        self._tare: list[np.ndarray] = []
        transitions: list[Transition] = []
        self._enter(Phase.TO_POS, now, transitions)
        return self._send(MotionRequest(self._above[:3, 3].copy(), self._quat.copy(),
                                        p.move_limits(), p.move_stiffness, p.move_damping,
                                        p.move_deviation_threshold, "to_pos"), now)

    def can_restart(self, now: float, window: float) -> bool:
        """Whether the running glance is still in To Pos, at most ``window`` s (glance time)
        after it started: so early that a driver restart seen now may have happened before the
        glance began (its rewound stamps raced the goal), and the arm has barely moved."""
        return self.phase == Phase.TO_POS and now - self._t_start <= window

    def restart(self, now: float) -> MotionRequest:
        """Start the running glance's To Pos again at ``now`` on a new driver clock (the driver
        restarted before the motion got under way, see ``can_restart``): same glance id, all
        times from ``now``, the first motion again (the controller starts it from wherever the
        driver now holds the arm). Raises GlanceRequestError unless in To Pos."""
        if self.phase != Phase.TO_POS:
            raise GlanceRequestError(Outcome.ERROR, f"cannot restart in {self.phase.name}")
        p = self.params
        self._t_start = float(now)
        self._t_phase = {Phase.TO_POS: float(now)}
        self._t_end = {}
        self._settle_until = None
        self._tare = []
        return self._send(MotionRequest(self._above[:3, 3].copy(), self._quat.copy(),
                                        p.move_limits(), p.move_stiffness, p.move_damping,
                                        p.move_deviation_threshold, "to_pos"), now)

    def cancel(self, now: float) -> Action:
        """The client cancelled: stop the approach or descent and go back up (Go Up); the
        glance then ends DONE with outcome CANCELED (a cancel during Go Up lets it finish)."""
        action = Action()
        if not self.busy:
            return action
        self._decided_in = self.phase
        if self.phase != Phase.GO_UP:
            self._outcome, self._message = Outcome.CANCELED, f"cancelled in {self.phase.name}"
            self._enter(Phase.GO_UP, now, action.transitions)
            action.motion = self._go_up(now)
        else:
            self._outcome = Outcome.CANCELED
            self._message = f"cancelled in GO_UP (after {self._message})"
        return action

    def abort(self, now: float, outcome: Outcome = Outcome.ERROR,
              message: str = "aborted") -> Action:
        """End a running glance now (driver lost, target rejected): FAILED, stop the arm."""
        action = Action(stop=True)
        if self.busy:
            self._finish(now, Phase.FAILED, outcome, message, action)
        return action

    # ------------------------------------------------------------------ the tick
    def on_tick(self, now: float, controller_state: int, tactile_max: float = 0.0,
                force: Sequence[float] | np.ndarray | None = None,
                deviation_event: Any = None,
                controller_target: Sequence[float] | None = None,
                controller_message: str = "") -> Action:
        """Advance on the latest readings: controller state (ControllerState value), max taxel
        of the latest image, raw F/T force (3,) in N (tared here), the controller's
        DeviationEvent of this cycle (or None; ``kind`` "high_force" for its force stop), the
        target position the controller reports with that state (None: no check) and its
        message (the reason of an ERROR, passed on in the result)."""
        action = Action()
        if not self.busy:
            return action
        p = self.params
        cs = self._acknowledged(ControllerState(int(controller_state)), controller_target)
        if getattr(deviation_event, "kind", "") == "high_force" and self.phase != Phase.GO_DOWN:
            deviation_event = None  # the late report of the stop that ended Go Down
        if cs == ControllerState.MOVING:
            self._seen_moving = True
        # A state from before the last request (ROS latency) must not count for it.
        fresh = self._seen_moving or now - self._t_sent >= p.state_latency_guard
        reached = fresh and cs == ControllerState.REACHED
        deviated = fresh and (deviation_event is not None or cs == ControllerState.STOPPED)
        fmag = self._contact_force(force)
        if deviated and deviation_event is None and controller_message.startswith(STOP_REQUESTED):
            # Someone else stopped the controller (its controller/stop service; a stop meant for
            # an earlier, aborted glance that arrived late): not a deviation of this glance
            self._finish(now, Phase.FAILED, Outcome.ERROR,
                         f"the Cartesian controller was stopped ({controller_message}) in "
                         f"{self.phase.name}", action)
            return action
        if fresh and cs == ControllerState.ERROR:
            why = f"controller error: {controller_message}" if controller_message \
                else "controller error"
            self._finish(now, Phase.FAILED, Outcome.ERROR, why, action)
            return action
        elapsed = now - self._t_phase[self.phase]

        if self.phase == Phase.TO_POS:
            if deviated:
                self._deviation = deviation_event
                self._finish(now, Phase.FAILED, Outcome.DEVIATION,
                             "deviation while moving to the pose above", action)
            elif elapsed > p.to_pos_timeout:
                action.stop = True
                self._finish(now, Phase.FAILED, Outcome.TIMEOUT,
                             f"To Pos took longer than {p.to_pos_timeout} s", action)
            elif reached:
                if self._settle_until is None:
                    self._settle_until = now + p.settle_time
                if force is not None:
                    self._tare.append(np.array(force, dtype=float))
                if now >= self._settle_until:
                    self._enter(Phase.GO_DOWN, now, action.transitions)
                    # F_free: mean over the settle window (the arm still rings a little).
                    self._f_free = np.mean(self._tare, axis=0) if self._tare else None
                    action.motion = self._descent(now)
            return action

        if self.phase == Phase.GO_DOWN:
            tick = self._down_ticks
            self._down_ticks += 1
            event: tuple[Outcome, str] | None = None
            if tactile_max >= p.pressure_threshold:
                event = (Outcome.SUCCESS, f"tactile {tactile_max:.3f} >= "
                                          f"{p.pressure_threshold}")
                action.capture = True
            elif p.housing_force <= fmag < p.max_force:
                event = (Outcome.HIGH_FORCE, f"housing contact: force {fmag:.2f} N >= "
                                             f"{p.housing_force} N, tactile max "
                                             f"{tactile_max:.3f} < {p.pressure_threshold}")
            elif fmag >= p.max_force or getattr(deviation_event, "kind", "") == "high_force":
                # the controller's own force stop (same threshold, checked at its loop rate)
                fmag = max(fmag, float(getattr(deviation_event, "value", 0.0) or 0.0))
                event = (Outcome.HIGH_FORCE, f"force {fmag:.2f} N >= {p.max_force} N")
            elif deviated:
                self._deviation = deviation_event
                val = getattr(deviation_event, "value", None)
                event = (Outcome.DEVIATION, "controller deviation"
                         + ("" if val is None else f" {val * 1e3:.1f} mm"))
            elif elapsed > p.go_down_timeout:
                event = (Outcome.TIMEOUT, f"Go Down took longer than {p.go_down_timeout} s")
            elif self._stage == "descend_fast" and (reached or now >= self._fast_until):
                action.motion = self._descent(now)
            elif reached and self._stage == "descend_slow":
                event = (Outcome.NO_CONTACT, f"reached min_height {p.min_height} m")
            elif self._stage == "descend_slow" and now >= self._slow_until + p.stall_time:
                event = (Outcome.STALLED, f"descent stalled: no event {p.stall_time:g} s after "
                                          f"the motion to min_height {p.min_height} m was "
                                          "planned to end (non-sensitive contact)")
            if event is not None:
                self._outcome, self._message = event
                self._decided_in = Phase.GO_DOWN
                self._event_time, self._event_tick = float(now), tick
                self._event_force, self._event_tactile = fmag, float(tactile_max)
                self._enter(Phase.GO_UP, now, action.transitions)
                action.motion = self._go_up(now)
            return action

        # GO_UP
        assert self._outcome is not None
        if deviated:
            self._deviation = self._deviation or deviation_event
            self._finish(now, Phase.FAILED, Outcome.DEVIATION,
                         f"deviation during Go Up (after {self._outcome.name})", action)
        elif elapsed > p.go_up_timeout:
            action.stop = True
            self._finish(now, Phase.FAILED, Outcome.TIMEOUT,
                         f"Go Up took longer than {p.go_up_timeout} s "
                         f"(after {self._outcome.name})", action)
        elif reached:
            self._finish(now, Phase.DONE, self._outcome, self._message, action)
        return action

    # ------------------------------------------------------------------ helpers
    def _acknowledged(self, state: ControllerState,
                      target: Sequence[float] | None) -> ControllerState:
        """REACHED / STOPPED only once the controller reports the target last sent (``target``
        None: the caller reads the controller synchronously, nothing can lag)."""
        if target is None or state not in (ControllerState.REACHED, ControllerState.STOPPED):
            return state
        sent = self._sent_pos
        if max(abs(float(a) - float(b)) for a, b in zip(target, sent, strict=True)) > 1e-6:
            return ControllerState.MOVING
        return state

    def _contact_force(self, force: Sequence[float] | np.ndarray | None) -> float:
        """|F - F_free| once tared (Go Down / Go Up), tracking the peak; 0 before."""
        if force is None or self.phase not in (Phase.GO_DOWN, Phase.GO_UP) \
                or self._f_free is None:
            return 0.0
        f = float(np.linalg.norm(np.asarray(force, dtype=float) - self._f_free))
        if math.isfinite(f):
            self._peak = max(self._peak, f)
            self.contact_force = f
        return f

    def _go_up(self, now: float) -> MotionRequest:
        p = self.params
        return self._send(MotionRequest(
            self._above[:3, 3].copy(), self._quat.copy(), p.lift_limits(), p.move_stiffness,
            p.move_damping, p.move_deviation_threshold, "go_up"), now)

    def _descent(self, now: float) -> MotionRequest:
        """Next descent motion: fast to h_slow (if above it), then slow to min_height."""
        p = self.params
        if self._stage is None and self._h_slow < p.approach_height - 1e-3:
            label, h, speed = "descend_fast", self._h_slow, p.fast_speed
        else:
            label, h, speed = "descend_slow", p.min_height, p.slow_speed
        start = self._above if self._stage is None else self._fast_goal
        self._stage = label
        pose = zone_sensor_pose(self.zones[self.zone], self.x, self.phi, h)
        # Planned end of this motion (the controller starts it from the measured pose, within
        # millimetres of `start`): the fast one hands over to the slow one then, without waiting
        # for the soft arm to settle (REACHED) at h_slow; the slow one is stalled stall_time
        # after it.
        plan = CartesianTrajectory(start[:3, 3], self._quat, pose[:3, 3], self._quat,
                                   p.descent_limits(speed))
        if label == "descend_fast":
            self._fast_until, self._fast_goal = float(now) + plan.duration, pose
        else:
            self._slow_until = float(now) + plan.duration
        return self._send(MotionRequest(pose[:3, 3].copy(), self._quat.copy(),
                                        p.descent_limits(speed), p.probe_stiffness,
                                        p.probe_damping, p.probe_deviation_threshold, label,
                                        max_contact_force=p.max_force), now)

    def _send(self, req: MotionRequest, now: float) -> MotionRequest:
        self._sent_pos = req.pos.copy()
        self._t_sent = float(now)
        self._seen_moving = False
        return req

    def _enter(self, phase: Phase, now: float, out: list[Transition],
               outcome: Outcome | None = None, message: str = "") -> None:
        if self.phase in self._t_phase:
            self._t_end[self.phase] = float(now)
        tr = Transition(self.glance_id, float(now), self.phase, phase, outcome, message)
        self.phase = phase
        self._t_phase[phase] = float(now)
        self.history.append(tr)
        out.append(tr)

    def _finish(self, now: float, phase: Phase, outcome: Outcome, message: str,
                action: Action) -> None:
        decided_in = self._decided_in if phase == Phase.DONE else self.phase
        self._enter(phase, now, action.transitions, outcome, message)

        def dur(ph: Phase) -> float:
            if ph not in self._t_phase:
                return 0.0
            return self._t_end.get(ph, float(now)) - self._t_phase[ph]

        self.result = GlanceResult(
            self.glance_id, self.zone, self.x, self.phi, outcome, message, self._event_time,
            self._event_tick, self._event_force, self._event_tactile, self._peak,
            dur(Phase.TO_POS), dur(Phase.GO_DOWN), dur(Phase.GO_UP), float(now) - self._t_start,
            self._above.copy(), self._deviation, decided_in)
        action.result = self.result
