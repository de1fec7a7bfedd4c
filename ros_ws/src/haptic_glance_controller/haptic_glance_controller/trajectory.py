"""Cartesian trajectory of the tool frame: straight line + slerp under one shared time scaling.

Path: p(s) = p0 + s (p1 - p0) and q(s) = slerp(q0, q1, s) on the shortest arc (the goal
quaternion is flipped when q0 . q1 < 0, so q and -q give the same motion), s in [0, 1].

Time scaling s(t): rest-to-rest, accelerate, cruise, decelerate, with cosine velocity ramps
(continuous acceleration, peak = the bound mid-ramp). Linear speed is L s' and angular speed
A s' (L: distance, A: rotation angle), so with s'max = min(v/L, w/A) and s''max = min(a/L,
alpha/A) both channels stay within their velocity and acceleration bounds and arrive together.
Why not trapezoidal: its acceleration steps rang the arm's ~2 Hz joint-impedance mode (11 mm
tracking error and 3 mm ringing after a 0.25 m/s move); why not min-jerk: for the same peak
velocity it is 1.9x longer. The descent of a glance cruises at exactly the configured speed.

Units: metres, radians, seconds. Quaternions are (w, x, y, z), MuJoCo's order.

``DEFAULTS`` below: the suggested limits of a motion that names none (copy to YAML).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from haptic_common.validation import finite_vector

DEFAULTS: dict[str, float] = {
    # m/s: a To Pos move of ~25 cm takes ~1.3 s; impedance tracking lag stays < 2 cm
    "max_linear_velocity": 0.25,
    # m/s^2: 0.25 s to full speed; inertial load on the F/T < 0.5 N
    "max_linear_acceleration": 1.0,
    # rad/s: the 0.6 pi tilt range in < 2 s
    "max_angular_velocity": 1.0,
    # rad/s^2
    "max_angular_acceleration": 4.0,
}

QUAT_NORM_TOLERANCE = 1e-3  # |norm - 1| accepted (and normalised away); more is an error
_EPS = 1e-12


@dataclass(frozen=True)
class MotionLimits:
    """Velocity / acceleration bounds of one Cartesian motion (all > 0 and finite)."""

    max_linear_velocity: float = DEFAULTS["max_linear_velocity"]  # m/s
    max_linear_acceleration: float = DEFAULTS["max_linear_acceleration"]  # m/s^2
    max_angular_velocity: float = DEFAULTS["max_angular_velocity"]  # rad/s
    max_angular_acceleration: float = DEFAULTS["max_angular_acceleration"]  # rad/s^2

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                v = float(value)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{f.name} must be a number, got {value!r}") from exc
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"{f.name} must be positive and finite, got {value!r}")
            object.__setattr__(self, f.name, v)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MotionLimits:
        """From a dict with (a subset of) the field names; unknown keys are an error."""
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown motion-limit keys: {sorted(unknown)}")
        return cls(**d)

    def with_defaults(self, max_linear_velocity: float = 0.0, max_linear_acceleration: float = 0.0,
                      max_angular_velocity: float = 0.0,
                      max_angular_acceleration: float = 0.0) -> MotionLimits:
        """Limits of a request where 0 means "this default" (CartesianTarget semantics)."""
        given = (max_linear_velocity, max_linear_acceleration, max_angular_velocity,
                 max_angular_acceleration)
        own = (self.max_linear_velocity, self.max_linear_acceleration,
               self.max_angular_velocity, self.max_angular_acceleration)
        return MotionLimits(*(o if g == 0.0 else g for g, o in zip(given, own, strict=True)))


def as_position(p: Sequence[float] | np.ndarray, name: str = "position") -> np.ndarray:
    """Checked (3,) float copy of a position."""
    return finite_vector(name, p, 3)


def as_unit_quat(q: Sequence[float] | np.ndarray, name: str = "quaternion") -> np.ndarray:
    """Checked unit quaternion (w, x, y, z): normalised if within 1e-3 of unit norm."""
    arr = finite_vector(f"{name} (w, x, y, z)", q, 4)
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise ValueError(f"{name} must be a unit quaternion, got norm {norm:.6g}")
    return arr / norm


def quat_angle(q0: np.ndarray, q1: np.ndarray) -> float:
    """Rotation angle (rad, in [0, pi]) between two unit quaternions, double cover handled."""
    # r = conj(q0) q1; 2 atan2(|r_vec|, |r_w|) stays accurate for tiny angles (acos does not).
    w0, v0 = q0[0], np.asarray(q0[1:])
    w1, v1 = q1[0], np.asarray(q1[1:])
    rw = w0 * w1 + float(np.dot(v0, v1))
    rv = w0 * v1 - w1 * v0 - np.cross(v0, v1)
    return 2.0 * math.atan2(float(np.linalg.norm(rv)), abs(rw))


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation from q0 (s = 0) to q1 (s = 1) on the shortest arc."""
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    d = min(d, 1.0)
    omega = math.acos(d)
    if omega < 1e-9:
        q = q0 + s * (q1 - q0)
    else:
        so = math.sin(omega)
        q = (math.sin((1.0 - s) * omega) / so) * q0 + (math.sin(s * omega) / so) * q1
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class _Profile:
    """Rest-to-rest profile of s from 0 to 1 with |s'| <= v and |s''| <= a.

    Cosine velocity ramps: s' = v_p (1 - cos(pi t / T)) / 2 over T = pi v_p / (2 a), then
    cruise at v_p, then the mirror image. Acceleration is continuous (0 at both ends of a ramp,
    peak a mid-ramp) and jerk bounded, so the ramps barely excite the arm's ~2 Hz impedance mode;
    a ramp covers v_p T / 2, like a linear ramp of the same duration.
    """

    v: float
    a: float

    @property
    def v_peak(self) -> float:
        # No cruise when two full ramps would overshoot: v_p T(v_p) = 1.
        return min(self.v, math.sqrt(2.0 * self.a / math.pi))

    @property
    def t_ramp(self) -> float:
        return math.pi * self.v_peak / (2.0 * self.a)

    @property
    def duration(self) -> float:
        vp, tr = self.v_peak, self.t_ramp
        return 2.0 * tr + max(0.0, 1.0 - vp * tr) / vp

    def _ramp(self, t: float) -> tuple[float, float]:
        vp, tr = self.v_peak, self.t_ramp
        w = math.pi / tr
        return 0.5 * vp * (t - math.sin(w * t) / w), 0.5 * vp * (1.0 - math.cos(w * t))

    def s(self, t: float) -> tuple[float, float]:
        """(s, s') at time t (clamped to [0, duration])."""
        vp, tr, total = self.v_peak, self.t_ramp, self.duration
        if t <= 0.0:
            return 0.0, 0.0
        if t >= total:
            return 1.0, 0.0
        if t < tr:
            return self._ramp(t)
        if t <= total - tr:
            return 0.5 * vp * tr + vp * (t - tr), vp
        s_r, v_r = self._ramp(total - t)
        return 1.0 - s_r, v_r


class CartesianTrajectory:
    """Tool-frame motion from (start_pos, start_quat) to (goal_pos, goal_quat) under ``limits``.

    ``sample(t)`` (t in seconds since the start) gives the pose; t <= 0 is the start, t >=
    ``duration`` is exactly the goal (the goal quaternion as given, normalised).
    """

    def __init__(self, start_pos: Sequence[float], start_quat_wxyz: Sequence[float],
                 goal_pos: Sequence[float], goal_quat_wxyz: Sequence[float],
                 limits: MotionLimits | None = None) -> None:
        self.limits = limits if limits is not None else MotionLimits()
        self.start_pos = as_position(start_pos, "start position")
        self.goal_pos = as_position(goal_pos, "goal position")
        self.start_quat = as_unit_quat(start_quat_wxyz, "start quaternion")
        self.goal_quat = as_unit_quat(goal_quat_wxyz, "goal quaternion")
        # Shortest arc: interpolate towards the goal's representative in q0's hemisphere.
        self._goal_q_near = self.goal_quat if np.dot(self.start_quat, self.goal_quat) >= 0 \
            else -self.goal_quat
        self._delta = self.goal_pos - self.start_pos
        self.length = float(np.linalg.norm(self._delta))  # m
        self.angle = quat_angle(self.start_quat, self.goal_quat)  # rad
        lim = self.limits
        v_s, a_s = math.inf, math.inf
        if self.length > _EPS:
            v_s = min(v_s, lim.max_linear_velocity / self.length)
            a_s = min(a_s, lim.max_linear_acceleration / self.length)
        if self.angle > _EPS:
            v_s = min(v_s, lim.max_angular_velocity / self.angle)
            a_s = min(a_s, lim.max_angular_acceleration / self.angle)
        self._profile = _Profile(v_s, a_s) if math.isfinite(v_s) else None
        self.duration = self._profile.duration if self._profile is not None else 0.0  # s

    def progress(self, t: float) -> tuple[float, float]:
        """(s, ds/dt) of the time scaling at t."""
        if self._profile is None:
            return 1.0, 0.0
        return self._profile.s(t)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Tool pose at t: (position (3,), unit quaternion (w, x, y, z))."""
        if self.done(t):
            return self.goal_pos.copy(), self.goal_quat.copy()
        s, _ = self.progress(t)
        if s <= 0.0:
            return self.start_pos.copy(), self.start_quat.copy()
        return self.start_pos + s * self._delta, slerp(self.start_quat, self._goal_q_near, s)

    def velocity(self, t: float) -> tuple[np.ndarray, float]:
        """(linear velocity (3,) m/s, angular speed rad/s) at t."""
        _, sd = self.progress(t)
        return sd * self._delta, sd * self.angle

    def done(self, t: float) -> bool:
        return t >= self.duration
