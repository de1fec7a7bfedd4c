"""KUKA-FRI-like joint-impedance law, the robot's own 1 kHz inner loop.

    tau = clip( K (clip(q_cmd, q_min, q_max) - q) - D qdot + bias,  -tau_max, tau_max )

``bias`` is MuJoCo's qfrc_bias (gravity + Coriolis/centrifugal), so in free space the arm behaves
like a spring-damper about q_cmd, as the real robot does in joint-impedance mode. The law holds
no MuJoCo state: it is a pure function of numpy arrays, testable on its own.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from haptic_common.validation import finite_vector


def impedance_torque(q_cmd: np.ndarray, q: np.ndarray, qdot: np.ndarray, stiffness: np.ndarray,
                     damping: np.ndarray, bias: np.ndarray, q_min: np.ndarray,
                     q_max: np.ndarray, tau_max: np.ndarray) -> np.ndarray:
    """Joint torques of the impedance law (all arrays of shape (n,))."""
    target = np.clip(q_cmd, q_min, q_max)
    tau = stiffness * (target - q) - damping * qdot + bias
    return np.clip(tau, -tau_max, tau_max)


class JointImpedance:
    """Holds the last validated joint-impedance command (the law itself runs in MuJoCo;
    impedance_torque is its reference, used by the tests)."""

    def __init__(self, q_min: Sequence[float], q_max: Sequence[float], tau_max: Sequence[float],
                 stiffness: Sequence[float], damping: Sequence[float],
                 max_stiffness: Sequence[float], max_damping: Sequence[float],
                 q_cmd: Sequence[float]) -> None:
        self.n = len(q_min)
        self.q_min = finite_vector("q_min", q_min, self.n)
        self.q_max = finite_vector("q_max", q_max, self.n)
        self.tau_max = finite_vector("tau_max", tau_max, self.n)
        self.max_stiffness = finite_vector("max_stiffness", max_stiffness, self.n)
        self.max_damping = finite_vector("max_damping", max_damping, self.n)
        self.q_cmd = np.zeros(self.n)
        self.stiffness = np.zeros(self.n)
        self.damping = np.zeros(self.n)
        self.set_command(q_cmd, stiffness, damping)

    def validate(self, q_cmd: Sequence[float] | np.ndarray,
                 stiffness: Sequence[float] | np.ndarray | None = None,
                 damping: Sequence[float] | np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Checked copies of a command; None keeps the current stiffness / damping.

        Raises ValueError (changing nothing) on wrong shape, non-finite values, negative gains,
        or gains above the configured maxima (which keep the explicit 1 kHz law stable).
        """
        q = finite_vector("q_target", q_cmd, self.n)
        k = (self.stiffness.copy() if stiffness is None
             else finite_vector("stiffness", stiffness, self.n))
        d = self.damping.copy() if damping is None else finite_vector("damping", damping, self.n)
        for name, v, vmax in (("stiffness", k, self.max_stiffness),
                              ("damping", d, self.max_damping)):
            if (v < 0).any() or (v > vmax).any():
                raise ValueError(f"{name} must be in [0, {vmax.tolist()}], got {v.tolist()}")
        return q, k, d

    def set_command(self, q_cmd: Sequence[float] | np.ndarray,
                    stiffness: Sequence[float] | np.ndarray | None = None,
                    damping: Sequence[float] | np.ndarray | None = None) -> None:
        """Store a new command; targets outside the joint limits are clamped when applied."""
        q, k, d = self.validate(q_cmd, stiffness, damping)
        self.q_cmd, self.stiffness, self.damping = q, k, d
