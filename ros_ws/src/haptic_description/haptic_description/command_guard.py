"""The driver side's check of a JointImpedanceCommand (docs/driver_contract.md): refuse, never
clamp. One algorithm for every driver (the MuJoCo sim, the mock driver, a hardware driver), so
the conformance suite tests the same rules everywhere.

A command is accepted only if its joint names are the robot's (any order, or none: the robot's
order), its position has one finite value per joint inside the joint range less the robot's
``joint_limit_margin`` (``for_robot``: the MJCF range, narrowed), it moves no joint
further than ``max_step`` from both the last accepted target and the measured position (when
given),
its stiffness/damping (if given) are finite, >= 0 and within the robot's maxima, and it asks for
no feed-forward torque. Anything else raises ValueError and leaves the guard unchanged.
``stale(now)`` says when the accepted stream stopped for ``timeout`` s: the driver then holds
its measured position, and the next command is checked against that position again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Accepted:
    q: np.ndarray  # joint targets in the robot's order (rad)
    stiffness: np.ndarray | None  # None: keep the current gains
    damping: np.ndarray | None


class CommandGuard:
    def __init__(self, joints: Sequence[str], lower: Sequence[float], upper: Sequence[float],
                 max_stiffness: Sequence[float], max_damping: Sequence[float],
                 max_step: float, timeout: float = math.inf) -> None:
        self.joints = tuple(joints)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.max_stiffness = np.asarray(max_stiffness, float)
        self.max_damping = np.asarray(max_damping, float)
        self.max_step = float(max_step)
        self.timeout = float(timeout)
        self.last: np.ndarray | None = None  # last accepted target
        self._accepted_at: float | None = None  # `now` of the last accepted command

    @classmethod
    def for_robot(cls, kin, robot) -> CommandGuard:
        """The guard of a robot (RobotConfig): the joint ranges of its MJCF (Kinematics) less
        its ``joint_limit_margin``, its gain maxima, step and timeout (robot.yaml)."""
        imp, r = robot.impedance, robot.robot
        margin = float(r["joint_limit_margin"])
        lower, upper = np.asarray(kin.lower) + margin, np.asarray(kin.upper) - margin
        if not (margin >= 0.0 and np.all(lower < upper)):
            raise ValueError(f"joint_limit_margin {margin} must be >= 0 and leave every range open")
        return cls(robot.joints, lower, upper, imp.max_stiffness, imp.max_damping,
                   float(r["max_command_step"]), float(r["command_timeout"]))

    def describe(self, info) -> None:
        """Fill the limit fields of a haptic_msgs/GetDriverInfo response (any object with them)."""
        info.joint_names = list(self.joints)
        info.joint_lower, info.joint_upper = self.lower.tolist(), self.upper.tolist()
        info.max_stiffness = self.max_stiffness.tolist()
        info.max_damping = self.max_damping.tolist()
        info.max_command_step = self.max_step

    def reset(self) -> None:
        """Forget the last target (after a restart or a stale-command hold)."""
        self.last = None
        self._accepted_at = None

    def stale(self, now: float) -> bool:
        """True once when no command was accepted for ``timeout`` s before ``now`` (same clock
        as the ``now`` given to check); the guard then forgets the last target."""
        if self._accepted_at is None or now - self._accepted_at <= self.timeout:
            return False
        self.reset()
        return True

    def check(self, names: Sequence[str], position: Sequence[float],
              stiffness: Sequence[float] = (), damping: Sequence[float] = (),
              torque: Sequence[float] = (), measured: Sequence[float] | None = None,
              now: float | None = None) -> Accepted:
        n = len(self.joints)
        names = list(names)
        if names and sorted(names) != sorted(self.joints):
            raise ValueError(f"joint names {names} do not match {list(self.joints)}")
        order = np.array([names.index(j) for j in self.joints]) if names else np.arange(n)

        def field(values: Sequence[float], what: str) -> np.ndarray | None:
            if len(values) == 0:
                return None
            if len(values) != n:
                raise ValueError(f"{what} has {len(values)} entries, expected {n}")
            arr = np.asarray(values, dtype=float)[order]
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{what} must be finite, got {arr.tolist()}")
            return arr

        q = field(position, "position")
        if q is None:
            raise ValueError("position is empty")
        bad = (q < self.lower) | (q > self.upper)
        if bad.any():
            j = int(np.argmax(bad))
            raise ValueError(f"{self.joints[j]} target {q[j]:.4f} rad is outside its range "
                             f"[{self.lower[j]:.4f}, {self.upper[j]:.4f}]")
        # A jump is a target far from both the last accepted one and where the joint is: a
        # target at the measured position (a hold after a collision pushed the arm away from
        # its command) is always a safe step, and refusing it would leave the driver pressing
        # on towards the old target with no way back.
        jump = np.full(n, np.inf)
        for ref in (self.last, measured):
            if ref is not None:
                jump = np.minimum(jump, np.abs(q - np.asarray(ref, dtype=float)))
        if (self.last is not None or measured is not None) and jump.max() > self.max_step:
            j = int(np.argmax(jump))
            raise ValueError(f"{self.joints[j]} target jumps {jump[j]:.4f} rad in one cycle "
                             f"from the last target and the measured position "
                             f"(max {self.max_step:g})")
        k, d = field(stiffness, "stiffness"), field(damping, "damping")
        for what, v, vmax in (("stiffness", k, self.max_stiffness),
                              ("damping", d, self.max_damping)):
            if v is not None and ((v < 0).any() or (v > vmax).any()):
                raise ValueError(f"{what} must be in [0, {vmax.tolist()}], got {v.tolist()}")
        tau = field(torque, "torque")  # wrong length or non-finite: refused like any field
        if tau is not None and np.any(tau != 0.0):
            raise ValueError("feed-forward torque is not supported")
        self.last = q.copy()
        self._accepted_at = now
        return Accepted(q, k, d)
