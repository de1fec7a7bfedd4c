"""The real-time world loop: physics steps anchored to wall time, each device ticked at its own
rate from the same physics, a stall skipped (and counted) instead of raced through."""

from __future__ import annotations

import numpy as np
import pytest
from haptic_emulators.world_loop import RealTimeWorld, every


class Physics:
    timestep = 0.001

    def __init__(self) -> None:
        self.steps = 0

    def step(self, n: int = 1) -> None:
        self.steps += n

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(3, float(self.steps)), np.zeros(3)

    def tactile_image(self) -> np.ndarray:
        return np.full((16, 16), self.steps / 1000.0)


class Recorder:
    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def step(self, now: float) -> None:
        self.calls.append((now,))

    def tick(self, now: float, *values) -> None:
        self.calls.append((now, *values))


def make(**kw) -> tuple[RealTimeWorld, Physics, Recorder, Recorder, Recorder]:
    phys, krc, box, pad = Physics(), Recorder(), Recorder(), Recorder()
    world = RealTimeWorld(phys, krc, box, pad, ft_rate=kw.get("ft_rate", 125.0),
                          tactile_rate=kw.get("tactile_rate", 125.0),
                          max_lag=kw.get("max_lag", 0.05))
    return world, phys, krc, box, pad


def test_physics_keeps_to_wall_time_and_devices_tick_at_their_rates() -> None:
    world, phys, krc, box, pad = make(ft_rate=500.0)
    assert world.run_due(10.0) == 1  # the first call anchors: one step now
    for k in range(1, 1001):  # a loop waking every 1 ms of wall time for 1 s
        world.run_due(10.0 + k * 0.001)
    assert phys.steps == 1001
    assert len(krc.calls) == 1001  # the KRC sees every step (answers arrive any time)
    assert len(box.calls) == 1001 // 2  # 500 Hz: every 2nd step, with that step's wrench
    assert len(pad.calls) == 1001 // 8  # 125 Hz
    assert box.calls[0][1][0] == 2.0 and pad.calls[0][1][0, 0] == pytest.approx(0.008)
    assert world.stats.stalls == 0 and world.stats.skipped_steps == 0


def test_a_late_wake_catches_up_within_max_lag() -> None:
    world, _phys, *_ = make()
    world.run_due(0.0)
    assert world.run_due(0.030) == 30  # 30 ms late: all 30 steps, none skipped
    assert world.stats.skipped_steps == 0
    assert world.next_due() == pytest.approx(0.031)


def test_a_stall_is_skipped_and_counted_not_raced() -> None:
    world, _phys, _krc, *_ = make(max_lag=0.05)
    world.run_due(0.0)
    done = world.run_due(2.0)  # the machine stalled 2 s
    assert done < 60  # no burst of 2000 steps (the devices' packets would bunch up)
    assert world.stats.stalls == 1 and world.stats.skipped_steps > 1900
    assert world.next_due() > 2.0
    assert world.status()["stalls"] == "1"


def test_device_rates_must_be_whole_physics_steps() -> None:
    assert every(125.0, 0.001, "x") == 8
    with pytest.raises(ValueError, match="whole number"):
        every(300.0, 0.001, "the Net F/T rate")
    with pytest.raises(ValueError, match="> 0"):
        every(0.0, 0.001, "the Myrmex frame rate")
