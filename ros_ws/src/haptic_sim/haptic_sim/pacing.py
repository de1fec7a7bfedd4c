"""Real-time pacing of the simulation loop: as fast as possible, or at a set real-time factor."""

from __future__ import annotations

import time
from collections.abc import Callable


class Pacer:
    """Keeps sim time at `real_time_factor` x wall time (0 = no pacing, as fast as possible).

    It paces against the start (not step to step), so short hiccups are caught up and the
    long-run factor is exact; after a stall longer than `max_lag` s it re-anchors instead of
    racing to catch up.
    """

    def __init__(self, real_time_factor: float, max_lag: float = 0.25,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not real_time_factor >= 0.0:
            raise ValueError(f"real_time_factor must be >= 0, got {real_time_factor}")
        self.rtf = float(real_time_factor)
        self.max_lag = max_lag
        self._clock, self._sleep = clock, sleep
        self._anchor: tuple[float, float] | None = None

    def wait(self, sim_time: float) -> None:
        """Block until wall time has caught up with `sim_time` (no-op when rtf is 0)."""
        if self.rtf == 0.0:
            return
        now = self._clock()
        if self._anchor is None:
            self._anchor = (now, sim_time)
            return
        wall0, sim0 = self._anchor
        due = wall0 + (sim_time - sim0) / self.rtf
        if now - due > self.max_lag:
            self._anchor = (now, sim_time)
        elif due > now:
            self._sleep(due - now)
