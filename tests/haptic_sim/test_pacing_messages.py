"""Real-time pacing (with a fake clock) and the tactile image encoding round trip."""

import numpy as np
import pytest
from haptic_common.messages import image_to_msg, msg_to_image, stamp, to_seconds
from haptic_sim.pacing import Pacer


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.t += s


def test_pacer_holds_the_factor_and_reanchors_after_a_stall():
    clock = FakeClock()
    pacer = Pacer(0.5, max_lag=0.25, clock=clock, sleep=clock.sleep)
    pacer.wait(0.0)
    for k in range(1, 11):  # 10 ms of sim time per cycle at rtf 0.5 -> 20 ms wall per cycle
        clock.t += 0.001  # the work itself
        pacer.wait(0.01 * k)
    assert clock.t == pytest.approx(100.2)
    clock.t += 5.0  # a long stall: no burst of catch-up, pace from here
    pacer.wait(0.11)
    clock.t += 0.001
    pacer.wait(0.12)
    assert clock.slept[-1] == pytest.approx(0.019)


def test_pacer_zero_never_sleeps_and_rejects_bad_factors():
    clock = FakeClock()
    pacer = Pacer(0.0, clock=clock, sleep=clock.sleep)
    for k in range(5):
        pacer.wait(k * 10.0)
    assert clock.slept == []
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError):
            Pacer(bad)


def test_tactile_image_round_trip_and_bad_layouts():
    img = np.random.default_rng(0).random((16, 16), dtype=np.float32)
    msg = image_to_msg(img, "myrmex_sensor", 12.345)
    assert (msg.height, msg.width, msg.encoding, msg.step) == (16, 16, "32FC1", 64)
    assert to_seconds(msg.header.stamp) == pytest.approx(12.345)
    np.testing.assert_array_equal(msg_to_image(msg), img)
    msg.encoding = "mono8"
    with pytest.raises(ValueError, match="32FC1"):
        msg_to_image(msg)


def test_stamp_rounds_to_nanoseconds():
    assert (stamp(1.9999999999).sec, stamp(1.9999999999).nanosec) == (2, 0)
    assert (stamp(3.25).sec, stamp(3.25).nanosec) == (3, 250_000_000)
    assert to_seconds(stamp(0.004)) == pytest.approx(0.004, abs=1e-12)
