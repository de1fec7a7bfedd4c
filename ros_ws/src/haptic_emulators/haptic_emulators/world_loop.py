"""One MuJoCo world in real time, serving every emulated device from the same physics.

The physics steps at its own timestep (1 ms), anchored to wall time; each device is ticked at
the steps where its own period falls: the KRC every step (it reads the remote's answers as
they come and sends a measurement packet each friOpen period), the Net F/T box at its RDT rate
with the F/T sensor's wrench, the Myrmex at its frame rate with the pad's pressure image. So a
glance pressed on the pad shows in the KRC's torques, the box's wrench and the Myrmex's frame
of the same instant, as on the real robot.

Clock-free: `run_due(now)` is given the wall time and steps what is due by then. A loop that
falls more than `max_lag` s behind (a stalled machine) skips ahead instead of racing, and
counts it: physics never runs faster than real time to catch up, since the devices' packets
would then bunch up as no real device's do.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


class Krc(Protocol):
    def step(self, now: float) -> None: ...


class FtBox(Protocol):
    def tick(self, now: float, force: np.ndarray, torque: np.ndarray) -> None: ...


class Tactile(Protocol):
    def tick(self, now: float, image: np.ndarray) -> None: ...


class Physics(Protocol):
    @property
    def timestep(self) -> float: ...
    def step(self, n: int = 1) -> None: ...
    def wrench(self) -> tuple[np.ndarray, np.ndarray]: ...
    def tactile_image(self) -> np.ndarray: ...


@dataclass
class LoopStats:
    steps: int = 0
    skipped_steps: int = 0  # physics steps dropped after a stall longer than max_lag
    stalls: int = 0
    worst_lag: float = 0.0  # s behind wall time at the start of a run_due call

    def as_dict(self) -> dict[str, str]:
        return {"physics_steps": str(self.steps), "skipped_steps": str(self.skipped_steps),
                "stalls": str(self.stalls), "worst_lag_ms": f"{self.worst_lag * 1e3:.2f}"}


def every(rate: float, dt: float, what: str) -> int:
    """Physics steps per period of `rate` Hz; the period must be a whole number of steps."""
    if not rate > 0.0:
        raise ValueError(f"{what} must be > 0 Hz, got {rate}")
    n = round(1.0 / (rate * dt))
    if n < 1 or abs(n * dt * rate - 1.0) > 1e-6:
        raise ValueError(f"{what}: a period of 1/{rate:g} s is not a whole number of "
                         f"{dt * 1e3:g} ms physics steps")
    return int(n)


class RealTimeWorld:
    """Steps `physics` in real time and ticks the devices on it (see the module docstring)."""

    def __init__(self, physics: Physics, krc: Krc | None, box: FtBox | None,
                 tactile: Tactile | None, ft_rate: float, tactile_rate: float,
                 max_lag: float = 0.05, clock: Callable[[], float] | None = None) -> None:
        self.physics = physics
        self.dt = float(physics.timestep)
        self.krc, self.box, self.tactile = krc, box, tactile
        self.ft_every = every(ft_rate, self.dt, "the Net F/T rate")
        self.tactile_every = every(tactile_rate, self.dt, "the Myrmex frame rate")
        self.max_lag = float(max_lag)
        self.stats = LoopStats()
        self._anchor: float | None = None  # wall time of physics step 0
        self._k = 0  # physics steps since the anchor
        self._clock = clock  # the wall time a device sees when it is ticked (None: `now`)

    def next_due(self) -> float:
        """Wall time of the next physics step (now, before the first run)."""
        return -np.inf if self._anchor is None else self._anchor + (self._k + 1) * self.dt

    def run_due(self, now: float) -> int:
        """Step every physics step due by `now` and tick the devices on them; steps done."""
        if self._anchor is None:
            self._anchor = now - self.dt
        lag = now - (self._anchor + (self._k + 1) * self.dt)
        self.stats.worst_lag = max(self.stats.worst_lag, lag)
        if lag > self.max_lag:
            skip = int(lag / self.dt)
            self._anchor += skip * self.dt
            self.stats.skipped_steps += skip
            self.stats.stalls += 1
        done = 0
        while self._anchor + (self._k + 1) * self.dt <= now + 1e-9:
            self._step(now if self._clock is None else self._clock())
            done += 1
        return done

    def _step(self, now: float) -> None:
        self._k += 1
        self.stats.steps += 1
        if self.krc is not None:
            self.krc.step(now)  # the answers in force for this step, a packet when due
        self.physics.step(1)
        k = self.stats.steps
        if self.box is not None and k % self.ft_every == 0:
            force, torque = self.physics.wrench()
            self.box.tick(now, force, torque)
        if self.tactile is not None and k % self.tactile_every == 0:
            self.tactile.tick(now, self.physics.tactile_image())

    def status(self) -> dict[str, Any]:
        return self.stats.as_dict()
