"""Replay timing, without ROS or a clock of its own (both injected, so tests run it instantly).

A message recorded at bag time t is published at wall time
`wall_start + (t - bag_start - start_offset) / rate`; messages before `bag_start +
start_offset` are skipped. While waiting, the player publishes the bag's current time (for
`/clock` consumers with `use_sim_time`) at `clock_hz`. `loop` starts over at the end.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

Message = tuple[str, int, bytes]  # (topic, bag time ns, raw CDR)
MAX_SLEEP_S = 0.05  # wake at least this often to notice a stop request
EPS_S = 1e-6  # what counts as "now": float rounding must neither skip nor spin


@dataclass(frozen=True)
class PlayOptions:
    rate: float = 1.0           # 2.0 = twice as fast
    start_offset: float = 0.0   # s into the bag to start at
    loop: bool = False
    clock_hz: float = 0.0       # 0: no /clock

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ValueError(f"rate must be > 0, got {self.rate}")
        if not self.start_offset >= 0:
            raise ValueError(f"start offset must be >= 0 s, got {self.start_offset}")
        if not self.clock_hz >= 0:
            raise ValueError(f"clock rate must be >= 0 Hz, got {self.clock_hz}")


class Player:
    """Publishes a bag's messages with their recorded spacing."""

    def __init__(self, messages: Callable[[], Iterable[Message]], bag_start_ns: int,
                 publish: Callable[[str, bytes], None], options: PlayOptions,
                 now: Callable[[], float], sleep: Callable[[float], None],
                 publish_clock: Callable[[int], None] | None = None) -> None:
        self.messages = messages
        self.bag_start_ns = bag_start_ns
        self.publish = publish
        self.options = options
        self.now = now
        self.sleep = sleep
        self.publish_clock = publish_clock if options.clock_hz > 0 else None
        self.published = 0

    def run(self, stop: Callable[[], bool] = lambda: False) -> int:
        """Play (once, or until `stop` when looping); returns messages published."""
        while True:
            if not self._play_once(stop) or not self.options.loop:
                return self.published

    def _play_once(self, stop: Callable[[], bool]) -> bool:
        o = self.options
        first_ns = self.bag_start_ns + int(o.start_offset * 1e9)
        wall_start = self.now()
        period = 1.0 / o.clock_hz if self.publish_clock is not None else 0.0
        next_clock = wall_start
        for topic, stamp, data in self.messages():
            if stamp < first_ns:
                continue
            due = wall_start + (stamp - first_ns) / 1e9 / o.rate
            while True:
                if stop():
                    return False
                t = self.now()
                if period and t >= next_clock - EPS_S:
                    self.publish_clock(first_ns + int((t - wall_start) * o.rate * 1e9))
                    next_clock += period
                    if next_clock <= t:  # fell behind (a slow publish): restart the grid
                        next_clock = t + period
                if t >= due - EPS_S:
                    break
                wait = min(due, next_clock) - t if period else due - t
                self.sleep(min(max(wait, EPS_S), MAX_SLEEP_S))
            self.publish(topic, data)
            self.published += 1
        return True
