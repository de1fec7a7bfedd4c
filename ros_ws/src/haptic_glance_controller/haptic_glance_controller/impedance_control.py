"""Per-cycle logic of the Cartesian-impedance controller node, without ROS.

Each control cycle (default 8 ms, the robot's joint-state cycle) the node calls
``update(q_measured, t_measured, now)``: the controller samples the Cartesian trajectory of the
current motion, solves damped-least-squares IK warm-started from the last solution (one robot
description, ``haptic_description.kinematics``) and returns the joint-impedance command to send
(joint target + per-motion stiffness/damping). As in the paper, the robot's joint impedance is
what makes contact safe; the controller monitors

    position deviation = |FK(q_cmd) - FK(q_measured)|   (tool frame, m)
    max joint deviation = max_i |q_cmd_i - q_measured_i|  (rad)

against the command in force when q was measured. Past the threshold during a motion it STOPS:
holds the measured pose (q_cmd := q_measured, the motion's stiffness) and reports a DEVIATION
event. That is how contact of non-sensorized robot parts is detected.

States (values = haptic_msgs/ControllerState): IDLE (nothing commanded yet: no commands), MOVING,
REACHED (trajectory done, the tool within reach tolerance and at rest: keeps sending the goal),
STOPPED (by stop() or a deviation: keeps sending the hold), ERROR (stale or invalid joint state, IK
failure: no commands until a new target is accepted with a fresh state, or reset()).

Stale state: ``now - t_measured > state_timeout`` -> ERROR, ``update`` returns None. ``now`` and
``t_measured`` must come from the same clock. A cycle runs on each new joint state, so the node
also calls ``check_state_age(now)`` from a wall-clock timer with ``now`` = the last stamp +
the wall time since it arrived: a silent driver (which also freezes sim time) then trips it.

Force stop: a target with ``max_contact_force`` > 0 (a probing motion) stops, like a deviation,
in the cycle where |F - F_tare| exceeds it (``update(..., force=...)`` gets the latest F/T
force). F_tare is the force at the first probing target after a non-probing one: a probing
sequence (fast then slow descent) keeps one tare, so a target that follows a force stop stops
again at once instead of re-taring with the contact force included. Here, not in a node: the
stop must run in every loop that runs this controller (node, plain loop, benchmarks).

Own command guard: every command is checked, before it is returned, by the drivers' own
algorithm (haptic_description.command_guard: joint range less the robot's margin, max step per
cycle, gain maxima). One that fails is never sent: the controller enters ERROR naming the joint
(``refused_commands`` counts them), and the driver holds its last command. A target whose IK goal
lies outside that range is refused by ``set_target``.

Every new target starts from the measured position (not the previous desired one), so
retargeting in contact (e.g. Go Up after a tactile event) never presses harder than the actual
penetration; its orientation starts from the commanded one unless they differ by more than
``restart_orientation_tolerance`` (then from the measured one).
Poses are in the Kinematics model's world frame (the robot description's; the base sits at
z = 0.75): the node converts from the robot base frame of PoseStamped.

``DEFAULTS`` below is the parameter set; the node's YAML restates it (a test keeps them equal).
The joint gains and their limits are the robot's (haptic_description config/robot.yaml).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any

import numpy as np
from haptic_common.validation import finite_vector
from haptic_description.command_guard import CommandGuard
from haptic_description.kinematics import Kinematics, orientation_error
from haptic_description.robot import default_robot

from .trajectory import DEFAULTS as LIMIT_DEFAULTS
from .trajectory import CartesianTrajectory, MotionLimits, as_position, as_unit_quat

DEFAULTS: dict[str, Any] = {
    # N m/rad, N m s/rad per joint, and their maxima (gains above are rejected: 1 kHz law
    # stability): the robot's, config/robot.yaml of haptic_description (~700 N/m at the pad)
    **default_robot().impedance.as_dict(),
    # motion limits of a target that names none (trajectory.DEFAULTS)
    **LIMIT_DEFAULTS,
    # m: tool position deviation that stops a motion (glance_probe's max_deviation); free-space
    # tracking lag at 0.25 m/s is ~1.5 cm
    "deviation_threshold": 0.03,
    # rad: max joint deviation that stops a motion; 0 = off (arm contacts also move the tool)
    "joint_deviation_threshold": 0.0,
    # m: trajectory done and the tool this close to the goal -> REACHED
    "reach_tolerance": 0.001,
    # rad: and the orientation this close
    "reach_orientation_tolerance": 0.01,
    # rad: a new motion starts from the commanded orientation (not the measured one) when they
    # differ by less than this: a transient wrist sway (~7 mrad on the soft wrist) must not be
    # frozen into the next motion (it tilted the pad 0.5 mm over 80 mm at contact)
    "restart_orientation_tolerance": 0.05,
    # m/s: and the tool slower than this (the arm rings a few mm at ~2 Hz after a fast stop)
    "reach_velocity_tolerance": 0.01,
    # s: joint state older than this -> ERROR, no commands (62 cycles of 8 ms: a loaded 2-core
    # machine delays single Python cycles by up to ~0.1 s; the driver holds its last command)
    "state_timeout": 0.5,
    # send q_des + (D/K) qdot_des: cancels the lag D qdot / K of a moving joint-impedance
    # spring (~17 mm at 0.25 m/s without it); deviation is still measured against q_des
    "velocity_feedforward": True,
    # 1/s: pull of the redundant (7th) degree of freedom, the elbow swivel, towards the
    # robot's home posture, inside the task's null space (the tool does not move). Without it
    # every motion starts from the measured joints and the swivel drifts with each collision:
    # the first 41x41x4 re-record ran joint 2 into its limit after ~400 glances. 1.0 holds it
    # (tests/haptic_glance_controller). It sets the arm's posture, so its compliance at the pad:
    # a dataset recorded with one value and run live with another is misread (a 2-glance
    # identification of the cuboid said "house" with 1.0 on a dataset recorded with 0)
    "posture_gain": 1.0,
    # IK: damped least squares (lambda), iterations per cycle, tolerances (m, rad)
    "ik_damping": 0.05,
    "ik_max_iter": 50,
    "ik_tol_pos": 1e-5,
    "ik_tol_rot": 1e-4,
}


class State(IntEnum):
    """Controller state; values match haptic_msgs/ControllerState."""

    IDLE = 0
    MOVING = 1
    REACHED = 2
    STOPPED = 3
    ERROR = 4



def _positive(name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound} and finite, got {value}")
    return v


@dataclass(frozen=True)
class ControllerParams:
    """All controller parameters (see DEFAULTS for units and reasons)."""

    stiffness: tuple[float, ...] = tuple(DEFAULTS["stiffness"])
    damping: tuple[float, ...] = tuple(DEFAULTS["damping"])
    max_stiffness: tuple[float, ...] = tuple(DEFAULTS["max_stiffness"])
    max_damping: tuple[float, ...] = tuple(DEFAULTS["max_damping"])
    limits: MotionLimits = field(default_factory=MotionLimits)
    deviation_threshold: float = DEFAULTS["deviation_threshold"]
    joint_deviation_threshold: float = DEFAULTS["joint_deviation_threshold"]
    reach_tolerance: float = DEFAULTS["reach_tolerance"]
    reach_orientation_tolerance: float = DEFAULTS["reach_orientation_tolerance"]
    reach_velocity_tolerance: float = DEFAULTS["reach_velocity_tolerance"]
    restart_orientation_tolerance: float = DEFAULTS["restart_orientation_tolerance"]
    state_timeout: float = DEFAULTS["state_timeout"]
    velocity_feedforward: bool = DEFAULTS["velocity_feedforward"]
    posture_gain: float = DEFAULTS["posture_gain"]
    ik_damping: float = DEFAULTS["ik_damping"]
    ik_max_iter: int = DEFAULTS["ik_max_iter"]
    ik_tol_pos: float = DEFAULTS["ik_tol_pos"]
    ik_tol_rot: float = DEFAULTS["ik_tol_rot"]

    def __post_init__(self) -> None:
        n = len(self.stiffness)
        for name in ("stiffness", "damping", "max_stiffness", "max_damping"):
            arr = finite_vector(name, getattr(self, name), n)
            if (arr < 0).any():
                raise ValueError(f"{name} must be >= 0, got {arr.tolist()}")
            object.__setattr__(self, name, tuple(arr.tolist()))
        for name, k, kmax in (("stiffness", self.stiffness, self.max_stiffness),
                              ("damping", self.damping, self.max_damping)):
            if any(a > b for a, b in zip(k, kmax, strict=True)):
                raise ValueError(f"default {name} {list(k)} exceeds its maximum {list(kmax)}")
        for name in ("deviation_threshold", "reach_tolerance",
                     "reach_orientation_tolerance", "reach_velocity_tolerance",
                     "restart_orientation_tolerance", "state_timeout",
                     "ik_damping", "ik_tol_pos", "ik_tol_rot"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        object.__setattr__(self, "joint_deviation_threshold",
                           _positive("joint_deviation_threshold", self.joint_deviation_threshold,
                                     allow_zero=True))
        object.__setattr__(self, "velocity_feedforward", bool(self.velocity_feedforward))
        object.__setattr__(self, "posture_gain",
                           _positive("posture_gain", self.posture_gain, allow_zero=True))
        if int(self.ik_max_iter) < 1:
            raise ValueError(f"ik_max_iter must be >= 1, got {self.ik_max_iter}")
        object.__setattr__(self, "ik_max_iter", int(self.ik_max_iter))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> ControllerParams:
        """From flat YAML-style keys (DEFAULTS' names; the four limit keys form ``limits``)."""
        d = dict(d or {})
        limit_keys = set(LIMIT_DEFAULTS)
        names = {f.name for f in fields(cls)} - {"limits"}
        unknown = set(d) - names - limit_keys
        if unknown:
            raise ValueError(f"unknown controller parameters: {sorted(unknown)}")
        limits = MotionLimits.from_dict({k: d.pop(k) for k in list(d) if k in limit_keys})
        for k in ("stiffness", "damping", "max_stiffness", "max_damping"):
            if k in d:
                d[k] = tuple(float(v) for v in d[k])
        return cls(limits=limits, **d)

    @classmethod
    def from_robot(cls, impedance: Mapping[str, Any],
                   overrides: Mapping[str, Any] | None = None) -> ControllerParams:
        """Gains and gain limits of a robot (RobotConfig.impedance.as_dict()), then
        ``overrides``."""
        base = {k: impedance[k] for k in ("stiffness", "damping", "max_stiffness", "max_damping")}
        return cls.from_dict({**base, **(overrides or {})})


@dataclass(frozen=True)
class DeviationEvent:
    """A motion stopped: the robot deviated from its command (contact of the arm), kind
    "deviation", or the F/T contact force passed the target's limit, kind "high_force"."""

    time: float  # controller time of detection (s)
    value: float  # tool position deviation (m) | contact force |F - F_tare| (N)
    threshold: float  # the threshold in force (m | N)
    max_joint_deviation: float  # rad
    actual_pos: np.ndarray  # tool pose from FK of the measured joints (world frame)
    actual_quat: np.ndarray
    kind: str = "deviation"  # deviation | high_force
    force: np.ndarray | None = None  # F/T force at the stop (N, sensor frame)


@dataclass(frozen=True)
class Command:
    """One joint-impedance command (haptic_msgs/JointImpedanceCommand) and what it means."""

    q: np.ndarray  # joint targets to send (rad): desired joints + velocity lead while moving
    stiffness: np.ndarray  # N m/rad
    damping: np.ndarray  # N m s/rad
    desired_pos: np.ndarray  # FK of q (tool frame, world)
    desired_quat: np.ndarray
    event: DeviationEvent | None = None  # set on the cycle that stopped on a deviation


@dataclass(frozen=True)
class Status:
    """Snapshot for haptic_msgs/ControllerState."""

    state: State
    actual_pos: np.ndarray | None
    actual_quat: np.ndarray | None
    desired_pos: np.ndarray | None
    desired_quat: np.ndarray | None
    target_pos: np.ndarray | None
    target_quat: np.ndarray | None
    position_deviation: float
    orientation_deviation: float
    max_joint_deviation: float
    message: str


class CartesianImpedanceController:
    """Cartesian trajectory -> IK -> joint-impedance commands, with deviation and staleness checks.

    The Kinematics object is owned by the controller (its IK damping is set from the params).
    """

    def __init__(self, kin: Kinematics,
                 params: ControllerParams | Mapping[str, Any] | None = None) -> None:
        self.kin = kin
        self.params = params if isinstance(params, ControllerParams) \
            else ControllerParams.from_dict(params)
        p = self.params
        if len(p.stiffness) != kin.n:
            raise ValueError(f"params have {len(p.stiffness)} joints, the robot has {kin.n}")
        kin.damping = p.ik_damping
        drv = CommandGuard.for_robot(kin, default_robot())
        self.command_guard = CommandGuard(drv.joints, drv.lower, drv.upper, p.max_stiffness,
                                          p.max_damping, drv.max_step)
        self.refused_commands = 0  # own commands that failed command_guard (never sent)
        self.rest_posture = np.asarray(default_robot().home, dtype=float)  # posture_gain's aim
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything: IDLE, no command, no joint state."""
        self.state = State.IDLE
        self.message = ""
        self.command_guard.reset()
        self.last_event: DeviationEvent | None = None
        self._q_meas: np.ndarray | None = None
        self._t_meas = -math.inf
        self._traj: CartesianTrajectory | None = None
        self._t0 = 0.0
        self._q_ik: np.ndarray | None = None
        self._q_cmd: np.ndarray | None = None  # desired joints (deviation reference)
        self._q_send: np.ndarray | None = None  # what is sent: q_cmd + velocity lead
        self._t_ik = 0.0
        self._cmd_pose: tuple[np.ndarray, np.ndarray] | None = None
        self._actual: tuple[np.ndarray, np.ndarray] | None = None
        self._tool_speed = math.inf  # m/s, from successive measured poses
        self._k = np.array(self.params.stiffness)
        self._d = np.array(self.params.damping)
        self._thr = self.params.deviation_threshold
        self._pos_dev = 0.0
        self._rot_dev = 0.0
        self._joint_dev = 0.0
        self._force: np.ndarray | None = None  # latest F/T force (N, sensor frame)
        self._force_limit = 0.0  # N, of the running motion (0 = off)
        self._force_tare: np.ndarray | None = None
        self._probing = False  # the last accepted target had a force limit

    @property
    def trajectory(self) -> CartesianTrajectory | None:
        return self._traj

    def status(self) -> Status:
        t = self._traj
        desired = self._cmd_pose
        return Status(self.state,
                      None if self._actual is None else self._actual[0].copy(),
                      None if self._actual is None else self._actual[1].copy(),
                      None if desired is None else desired[0].copy(),
                      None if desired is None else desired[1].copy(),
                      None if t is None else t.goal_pos.copy(),
                      None if t is None else t.goal_quat.copy(),
                      self._pos_dev, self._rot_dev, self._joint_dev, self.message)

    # ------------------------------------------------------------------ requests
    def set_target(self, pos: Sequence[float], quat: Sequence[float],
                   limits: MotionLimits | None = None,
                   stiffness: Sequence[float] | None = None,
                   damping: Sequence[float] | None = None,
                   deviation_threshold: float | None = None, *, now: float,
                   max_contact_force: float = 0.0) -> float:
        """Start a motion from the measured pose to (pos, quat wxyz); returns its duration (s).

        Raises ValueError, changing nothing, for a non-finite or non-unit target, bad gains or
        threshold, no/stale joint state, a force limit without any F/T reading, or a goal the IK
        cannot reach. Accepted in any state (a new target replaces the current motion; it also
        leaves STOPPED and ERROR).
        """
        p = self.params
        n = self.kin.n
        goal_p = as_position(pos, "target position")
        goal_q = as_unit_quat(quat, "target quaternion")
        lim = limits if limits is not None else p.limits
        if not isinstance(lim, MotionLimits):
            raise ValueError(f"limits must be MotionLimits, got {type(lim).__name__}")
        k = np.array(p.stiffness) if stiffness is None or len(stiffness) == 0 \
            else finite_vector("stiffness", stiffness, n)
        d = np.array(p.damping) if damping is None or len(damping) == 0 \
            else finite_vector("damping", damping, n)
        for name, v, vmax in (("stiffness", k, p.max_stiffness), ("damping", d, p.max_damping)):
            if (v < 0).any() or (v > np.array(vmax)).any():
                raise ValueError(f"{name} must be in [0, {list(vmax)}], got {v.tolist()}")
        thr = p.deviation_threshold if deviation_threshold in (None, 0.0) \
            else _positive("deviation_threshold", deviation_threshold)  # type: ignore[arg-type]
        limit = float(max_contact_force or 0.0)
        if not (math.isfinite(limit) and limit >= 0.0):
            raise ValueError(f"max_contact_force must be >= 0 and finite, got {max_contact_force}")
        if limit > 0.0 and self._force is None:
            raise ValueError("a force-limited motion needs F/T readings; none received yet")
        if self._q_meas is None:
            raise ValueError("no joint state received yet")
        if now - self._t_meas > p.state_timeout:
            raise ValueError(f"joint state is stale ({now - self._t_meas:.3f} s old)")
        q_goal, ok = self.kin.ik(goal_p, goal_q, self._q_meas, max_iter=200,
                                 tol_pos=p.ik_tol_pos, tol_rot=p.ik_tol_rot)
        if not ok:
            raise ValueError(f"target {goal_p.round(4).tolist()} is not reachable (IK failed)")
        g = self.command_guard
        out = (q_goal < g.lower) | (q_goal > g.upper)
        if out.any():
            j = int(np.argmax(out))
            raise ValueError(f"target {goal_p.round(4).tolist()} needs {g.joints[j]} at "
                             f"{q_goal[j]:.3f} rad, outside its accepted range "
                             f"[{g.lower[j]:.3f}, {g.upper[j]:.3f}] (joint_limit_margin)")
        start_p, start_q = self.kin.fk(self._q_meas)
        if self._cmd_pose is not None and self.state != State.ERROR and np.linalg.norm(
                orientation_error(self._cmd_pose[1], start_q)) <= p.restart_orientation_tolerance:
            start_q = self._cmd_pose[1].copy()
        traj = CartesianTrajectory(start_p, start_q, goal_p, goal_q, lim)
        # Commit.
        self._traj, self._t0 = traj, float(now)
        self._q_ik, self._t_ik = self._q_meas.copy(), float(now)
        # The deviation reference restarts at the measured pose: the previous motion's command
        # (e.g. a soft press below the surface) must not count against the new one.
        self._set_cmd(self._q_meas)
        self._k, self._d, self._thr = k, d, thr
        if limit > 0.0 and not self._probing:
            self._force_tare = self._force.copy()  # type: ignore[union-attr]
        self._force_limit, self._probing = limit, limit > 0.0
        self.state, self.message = State.MOVING, ""
        return traj.duration

    def stop(self, reason: str = "stop requested") -> None:
        """Hold the measured pose (STOPPED); without any joint state there is nothing to hold."""
        if self._q_meas is None:
            self.message = reason
            return
        self._hold(reason)

    # ------------------------------------------------------------------ cycle
    def update(self, q_measured: Sequence[float], t_measured: float, now: float,
               force: Sequence[float] | np.ndarray | None = None) -> Command | None:
        """One control cycle: the command to send, or None (IDLE / ERROR: send nothing).

        ``force``: the latest F/T force (3,) in N, if any arrived since the last cycle."""
        p = self.params
        if force is not None and not self.observe_force(force):
            return None
        try:
            q = finite_vector("measured joint state", q_measured, self.kin.n)
        except ValueError as exc:
            self._error(str(exc))
            return None
        new_sample = t_measured > self._t_meas
        t_prev = self._t_meas
        if t_measured >= self._t_meas:
            self._q_meas, self._t_meas = q, float(t_measured)
        age = now - self._t_meas
        if age > p.state_timeout:
            self._error(f"joint state stale: {age:.3f} s old (timeout {p.state_timeout} s)")
            return None
        q = self._q_meas
        prev = self._actual
        self._actual = self.kin.fk(q)
        if new_sample and prev is not None and math.isfinite(t_prev):
            self._tool_speed = float(np.linalg.norm(self._actual[0] - prev[0])
                                     / (self._t_meas - t_prev))
        if self._q_cmd is not None and self._cmd_pose is not None:
            self._pos_dev = float(np.linalg.norm(self._cmd_pose[0] - self._actual[0]))
            self._rot_dev = float(np.linalg.norm(
                orientation_error(self._cmd_pose[1], self._actual[1])))
            self._joint_dev = float(np.abs(self._q_cmd - q).max())
        if self.state in (State.IDLE, State.ERROR):
            return None
        if self.state == State.MOVING and self._force_limit > 0.0 and self._force is not None \
                and self._force_tare is not None:
            contact = float(np.linalg.norm(self._force - self._force_tare))
            if contact > self._force_limit:
                event = DeviationEvent(float(now), contact, self._force_limit, self._joint_dev,
                                       self._actual[0].copy(), self._actual[1].copy(),
                                       "high_force", self._force.copy())
                self.last_event = event
                self._hold(f"contact force {contact:.1f} N > {self._force_limit:g} N")
                return self._command(event)
        if self.state == State.MOVING:
            jthr = p.joint_deviation_threshold
            if self._pos_dev > self._thr or (jthr > 0.0 and self._joint_dev > jthr):
                event = DeviationEvent(float(now), self._pos_dev, self._thr, self._joint_dev,
                                       self._actual[0].copy(), self._actual[1].copy())
                self.last_event = event
                self._hold(f"deviation {self._pos_dev * 1e3:.1f} mm > "
                           f"{self._thr * 1e3:.1f} mm (joints {self._joint_dev:.3f} rad)")
                return self._command(event)
            return self._track(now)
        return self._command()

    def _track(self, now: float) -> Command | None:
        p, traj = self.params, self._traj
        assert traj is not None and self._q_ik is not None and self._actual is not None
        t = now - self._t0
        pos, quat = traj.sample(t)
        q0 = self._q_ik
        if p.posture_gain > 0.0 and now > self._t_ik:
            q0 = q0 + self._null_space_step(q0, p.posture_gain * min(now - self._t_ik, 0.1))
        q_new, ok = self.kin.ik(pos, quat, q0, max_iter=p.ik_max_iter,
                                tol_pos=p.ik_tol_pos, tol_rot=p.ik_tol_rot)
        if not ok:
            self._error(f"IK failed at {pos.round(4).tolist()} (t = {t:.3f} s)")
            return None
        lead = None
        if p.velocity_feedforward and now > self._t_ik:
            qdot = (q_new - self._q_ik) / (now - self._t_ik)
            lead = np.divide(self._d * qdot, self._k, out=np.zeros_like(qdot),
                             where=self._k > 0.0)
        self._q_ik, self._t_ik = q_new, float(now)
        self._set_cmd(q_new, lead)
        if traj.done(t):
            err = float(np.linalg.norm(traj.goal_pos - self._actual[0]))
            rot = float(np.linalg.norm(orientation_error(traj.goal_quat, self._actual[1])))
            if (err <= p.reach_tolerance and rot <= p.reach_orientation_tolerance
                    and self._tool_speed <= p.reach_velocity_tolerance):
                self.state = State.REACHED
        return self._command()

    # ------------------------------------------------------------------ helpers
    def _null_space_step(self, q: np.ndarray, fraction: float) -> np.ndarray:
        """``fraction`` of the way from q towards the rest posture, projected into the
        null space of the tool's 6-D task (I - J+ J): only the elbow swivel moves."""
        jac = self.kin.jacobian(q)
        pinv = np.linalg.pinv(jac, rcond=1e-3)
        return (np.eye(len(q)) - pinv @ jac) @ (fraction * (self.rest_posture - q))

    def _set_cmd(self, q: np.ndarray, lead: np.ndarray | None = None) -> None:
        self._q_cmd = q.copy()
        self._q_send = q.copy() if lead is None else q + lead
        self._cmd_pose = self.kin.fk(q)

    def _hold(self, reason: str) -> None:
        assert self._q_meas is not None
        self._set_cmd(self._q_meas)
        self._force_limit = 0.0
        self.state, self.message = State.STOPPED, reason

    def observe_force(self, force: Sequence[float] | np.ndarray) -> bool:
        """Take a new F/T force reading (3,) in N (sensor frame); a non-finite one -> ERROR."""
        f = np.asarray(force, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            self._error(f"F/T force must be 3 finite values, got {f.tolist()}")
            return False
        self._force = f.copy()
        return True

    def check_state_age(self, now: float) -> bool:
        """Between cycles (a wall-clock timer): ERROR if the last joint state is older than
        ``state_timeout`` at ``now`` (same clock as the stamps); True if it is fresh."""
        age = now - self._t_meas
        if age <= self.params.state_timeout:
            return True
        if self.state in (State.MOVING, State.REACHED, State.STOPPED):
            self._error(f"joint state stale: {age:.3f} s old (timeout "
                        f"{self.params.state_timeout} s): driver lost?")
        return False

    def fault(self, reason: str) -> None:
        """Enter ERROR from outside (e.g. the node's wall-clock watchdog: a dead driver also
        freezes sim time, so staleness measured in stamps alone would never trip)."""
        self._error(reason)

    def _error(self, reason: str) -> None:
        self.state, self.message = State.ERROR, reason
        self.command_guard.reset()  # after an error the next command is checked vs measured

    def _command(self, event: DeviationEvent | None = None) -> Command | None:
        if self.state != State.MOVING:
            self._q_send = self._q_cmd  # no lead while holding
        assert self._q_send is not None and self._cmd_pose is not None
        try:
            self.command_guard.check((), self._q_send, self._k, self._d, measured=self._q_meas)
        except ValueError as exc:
            # The velocity lead is the controller's own feed-forward, not the target: a lead
            # that alone makes the step too big (the first cycles of a motion whose IK step
            # includes a start-orientation correction) is dropped for this cycle.
            try:
                if np.array_equal(self._q_send, self._q_cmd):
                    raise
                self.command_guard.check((), self._q_cmd, self._k, self._d,
                                         measured=self._q_meas)
                self._q_send = self._q_cmd
            except ValueError:
                self.refused_commands += 1
                self._error(f"refused to send its own command: {exc}")
                return None
        return Command(self._q_send.copy(), self._k.copy(), self._d.copy(),
                       self._cmd_pose[0].copy(), self._cmd_pose[1].copy(), event)


__all__ = ["DEFAULTS", "CartesianImpedanceController", "Command", "ControllerParams",
           "DeviationEvent", "State", "Status"]
