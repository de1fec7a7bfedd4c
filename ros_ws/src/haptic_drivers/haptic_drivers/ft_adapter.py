"""F/T sensor raw readings -> the contract's `ft_sensor/wrench` reading, without ROS or a clock.

Each raw reading (force (3,) N, torque (3,) N m, its time t in s, passed in) goes through

    1. sign:   w = sign * raw. The contract's wrench (frame `ft_sensor`) is the force of the
               robot side on the tool side; a sensor reporting the tool's force on the robot
               sets sign = -1.
    2. bias:   w - bias. Default: no bias (zero). The glance controller tares itself per glance
               (F_free before each descent), so the stack needs no bias here; `tare(n)` is an
               operator action (e.g. to read absolute forces): the mean of the next n signed
               readings becomes the bias, applied from the reading that completes the window.
    3. filter: first-order low-pass with cutoff `cutoff_hz` (0 = off), discretised with the
               actual time step between readings, y += alpha (x - y) with
               alpha = 1 - exp(-2 pi fc dt): exact for a step held over dt, so an irregular
               driver rate changes nothing but the sampling. The first reading, and one whose
               time goes backwards (a driver or clock restart), reset the filter to the reading;
               a repeated time (dt = 0) leaves the output as it was.

Input is refused, never clamped: a non-finite value or a wrong shape raises ValueError and
changes no state. A new bias shifts the filter state by the bias change, so the output drops the
old bias at once instead of gliding over the time constant.

``DEFAULTS`` is the parameter set; the node declares it and config/adapters.yaml restates it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from haptic_common.validation import finite_vector

DEFAULTS: dict[str, Any] = {
    "cutoff_hz": 0.0,  # Hz: low-pass cutoff; 0 = off (the glance stops want the raw force)
    "sign": 1,         # +1: the sensor reports robot-on-tool (the contract); -1: tool-on-robot
}


@dataclass(frozen=True)
class FtParams:
    """Parameters of the F/T adapter (see DEFAULTS and the module docstring)."""

    cutoff_hz: float = DEFAULTS["cutoff_hz"]
    sign: int = DEFAULTS["sign"]

    def __post_init__(self) -> None:
        c = self.cutoff_hz
        if isinstance(c, bool) or not isinstance(c, (int, float, np.integer, np.floating)) \
                or not math.isfinite(c) or c < 0.0:
            raise ValueError(f"cutoff_hz must be finite and >= 0 (0 = no filter), got {c!r}")
        object.__setattr__(self, "cutoff_hz", float(c))
        if isinstance(self.sign, bool) or self.sign not in (1, -1):
            raise ValueError(f"sign must be 1 or -1, got {self.sign!r}")
        object.__setattr__(self, "sign", int(self.sign))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> FtParams:
        d = dict(d or {})
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown ft_adapter parameters: {sorted(unknown)}")
        return cls(**d)


@dataclass(frozen=True)
class FtReading:
    """An adapted reading: force (3,) N, torque (3,) N m, at t (s)."""

    force: np.ndarray
    torque: np.ndarray
    t: float


class FtAdapter:
    """Sign, optional bias and low-pass of an F/T stream; state: filter, bias, a running tare."""

    def __init__(self, params: FtParams | None = None) -> None:
        self.params = params or FtParams()
        self._bias = np.zeros(6)
        self._state: np.ndarray | None = None  # filter output, (6,)
        self._t: float | None = None
        self._tare_n = 0  # readings the running tare still needs (0: none running)
        self._tare_sum = np.zeros(6)
        self._tare_count = 0
        self.filter_resets = 0  # times a reading's time went backwards

    @property
    def bias(self) -> tuple[np.ndarray, np.ndarray]:
        """(force, torque) subtracted from every signed reading."""
        return self._bias[:3].copy(), self._bias[3:].copy()

    @property
    def taring(self) -> bool:
        return self._tare_n > 0

    @property
    def last_time(self) -> float | None:
        """Time of the last accepted reading (None before the first)."""
        return self._t

    def tare(self, n_samples: int) -> None:
        """Average the next `n_samples` readings into the bias (restarts a running tare)."""
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) \
                or n_samples < 1:
            raise ValueError(f"tare needs a positive number of samples, got {n_samples!r}")
        self._tare_n = int(n_samples)
        self._tare_sum = np.zeros(6)
        self._tare_count = 0

    def clear_bias(self) -> None:
        """Back to no bias (and cancel a running tare)."""
        self._set_bias(np.zeros(6))
        self._tare_n = 0

    def reset_filter(self) -> None:
        """Forget the filter state: the next reading passes unfiltered."""
        self._state = None
        self._t = None

    def update(self, force: Sequence[float] | np.ndarray, torque: Sequence[float] | np.ndarray,
               t: float) -> FtReading:
        """Adapt one raw reading; ValueError (state unchanged) on a bad one."""
        w = np.concatenate([finite_vector("force", force, 3), finite_vector("torque", torque, 3)])
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) \
                or not math.isfinite(t):
            raise ValueError(f"reading time must be a finite number of seconds, got {t!r}")
        t = float(t)
        w *= self.params.sign
        if self._tare_n:
            self._tare_sum += w
            self._tare_count += 1
            if self._tare_count >= self._tare_n:
                self._set_bias(self._tare_sum / self._tare_count)
                self._tare_n = 0
        x = w - self._bias
        if self._state is None or self._t is None or t < self._t:
            self.filter_resets += self._t is not None
            self._state = x
        elif self.params.cutoff_hz > 0.0:
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.params.cutoff_hz * (t - self._t))
            self._state = self._state + alpha * (x - self._state)
        else:
            self._state = x
        self._t = t
        return FtReading(self._state[:3].copy(), self._state[3:].copy(), t)

    def _set_bias(self, bias: np.ndarray) -> None:
        if self._state is not None:
            self._state = self._state - (bias - self._bias)
        self._bias = np.array(bias, dtype=float)
