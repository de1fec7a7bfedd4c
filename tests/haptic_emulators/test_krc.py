"""KrcCore alone, with hand-built command packets: the handshake, quality, fallbacks, refusals."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from haptic_drivers import fri_packets as fp
from haptic_emulators.arm_physics import MujocoArm
from haptic_emulators.krc import KrcConfig, KrcCore, absolute_damping, damping_ratio
from haptic_sim.simulator import HapticSimulator
from krc_stub import PERIOD, STIFFNESS, StubRemote

FAST = 0.0005  # s: an answer well within 1/4 period


@pytest.fixture(scope="module")
def shared_sim() -> HapticSimulator:
    return HapticSimulator(seed=0)


@pytest.fixture
def sim(shared_sim: HapticSimulator) -> Iterator[HapticSimulator]:
    shared_sim.reset()
    yield shared_sim


@pytest.fixture
def core(sim: HapticSimulator) -> KrcCore:
    c = KrcCore(MujocoArm(sim), KrcConfig(period=PERIOD))
    c.open(0.0)
    return c


class Loop:
    """Cycle k: the KRC sends at k * PERIOD; the remote answers `latency` later (None: not)."""

    def __init__(self, core: KrcCore, remote: StubRemote | None = None) -> None:
        self.core, self.remote, self.k = core, remote or StubRemote(), 0
        self.outcome = ""

    def cycle(self, latency: float | None = FAST, **answer: object) -> np.void:
        self.k += 1
        t = self.k * PERIOD
        rec = fp.decode_measurement(self.core.measurement(t))
        if latency is not None:
            self.outcome = self.core.answer(t + latency, self.remote.answer(rec, **answer))
        return rec

    def run(self, n: int, latency: float | None = FAST, **answer: object) -> np.void:
        for _ in range(n):
            rec = self.cycle(latency, **answer)
        return rec

    def to_cmd(self, limit: int = 400) -> np.void:
        for _ in range(limit):
            rec = self.cycle()
            if rec["state"] == fp.STATE_CMD:
                return rec
        raise AssertionError(f"no CMD after {limit} cycles: {self.core.status()}")


def test_open_gives_monitor_and_a_full_packet(sim: HapticSimulator, core: KrcCore) -> None:
    pkt = core.measurement(0.5)
    assert len(pkt) == fp.MEASUREMENT_SIZE
    rec = fp.decode_measurement(pkt)
    arm = core.arm
    q, _, tau = sim.joint_state()
    assert (rec["state"], rec["quality"], rec["sendSeqCount"]) == (fp.STATE_MON,
                                                                 fp.UNACCEPTABLE, 1)
    assert rec["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_OPENED
    assert rec["control"] == fp.POSITION and rec["power"] == 0x7F
    assert rec["desiredMsrSampleTime"] == rec["desiredCmdSampleTime"] == np.float32(PERIOD)
    assert rec["timestamp"] == pytest.approx(0.5)
    np.testing.assert_allclose(rec["msrJntPos"], q, atol=1e-6)
    np.testing.assert_allclose(rec["cmdJntPos"], q, atol=1e-6)  # friOpen holds the measured
    np.testing.assert_array_equal(rec["cmdJntPosFriOffset"], 0.0)
    np.testing.assert_allclose(rec["msrJntTrq"], tau, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(rec["massMatrix"].reshape(7, 7), arm.mass_matrix(), rtol=1e-6)
    np.testing.assert_allclose(rec["gravity"], arm.gravity(), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rec["jacobian"].reshape(6, 7), arm.jacobian(), atol=1e-6)
    np.testing.assert_allclose(rec["msrCartPos"].reshape(3, 4), arm.cart_pose(), atol=1e-6)
    assert fp.decode_measurement(core.measurement(0.508))["sendSeqCount"] == 2


def test_closed_core_sends_nothing(sim: HapticSimulator) -> None:
    core = KrcCore(MujocoArm(sim))
    with pytest.raises(RuntimeError):
        core.measurement(0.0)
    assert core.answer(0.0, StubRemote().answer(fp.encode_measurement())) == "after_close"
    assert core.counts["after_close"] == 1


@pytest.mark.parametrize(("latency", "quality"), [
    (0.0015, fp.PERFECT),  # <= 1/4 period
    (0.003, fp.OK),  # <= 1/2 period
    (0.006, fp.BAD),  # answered, late
    (None, fp.UNACCEPTABLE)])
def test_quality_from_answer_latency(core: KrcCore, latency: float | None,
                                     quality: int) -> None:
    loop = Loop(core, StubRemote(request=0))
    loop.run(9, latency)
    assert loop.cycle(latency)["quality"] == fp.UNACCEPTABLE  # 9 cycles done: too few
    assert loop.cycle(latency)["quality"] == quality


def test_quality_from_answer_rate_and_statistics(core: KrcCore) -> None:
    loop = Loop(core, StubRemote(request=0))
    for k in range(100):  # 2 % misses: answer rate 0.98, no longer PERFECT, still OK
        loop.cycle(None if k in (7, 58) else 0.001 + 0.001 * (k % 2))
    rec = loop.cycle()
    assert rec["quality"] == fp.OK
    assert rec["answerRate"] == pytest.approx(0.98)
    assert rec["missRate"] == pytest.approx(0.02, abs=1e-6)
    assert rec["missCounter"] == 2
    assert rec["latency"] == pytest.approx(0.0015, abs=1e-5)
    assert rec["jitter"] == pytest.approx(0.0005, abs=1e-5)  # std of 1 ms / 2 ms answers
    for _ in range(30):  # 10 % misses: BAD
        loop.cycle(None)
        loop.run(9)
    assert loop.cycle()["quality"] == fp.BAD
    loop.run(3, None)  # a streak of three misses: UNACCEPTABLE at once
    assert loop.cycle()["quality"] == fp.UNACCEPTABLE


def test_handshake_reaches_command_mode_after_settle(sim: HapticSimulator,
                                                     core: KrcCore) -> None:
    loop = Loop(core)
    rec = loop.to_cmd()
    # quality counts from the 11th packet (10 cycles done), PERFECT for 20 cycles: the 30th
    assert loop.k == 30 and rec["sendSeqCount"] == 30
    assert rec["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_STARTED
    assert rec["control"] == fp.JNT_IMP and rec["quality"] == fp.PERFECT
    assert rec["reflSeqCount"] == loop.remote.seq - 1  # the last answer's sendSeqCount
    assert core.counts["cmd_entries"] == 1 and core.counts["mirrored"] == 29


def test_no_start_without_request_or_with_another_strategy(core: KrcCore) -> None:
    rec = Loop(core, StubRemote(request=0)).run(60)
    assert rec["state"] == fp.STATE_MON and rec["quality"] == fp.PERFECT
    assert rec["control"] == fp.POSITION
    rec = Loop(core, StubRemote(strategy=fp.KRL_STRATEGY_JOINT_POSITION)).run(60)
    assert rec["state"] == fp.STATE_MON
    assert core.counts["strategy_refused"] == 1  # once per request, not once per cycle


def test_flags_must_suit_joint_impedance_to_start(core: KrcCore) -> None:
    loop = Loop(core, StubRemote(flags=fp.JNTPOS | fp.CARTSTIFF))
    assert loop.run(60)["state"] == fp.STATE_MON
    assert core.counts["start_blocked_flags"] == 1
    loop.remote.flags = fp.JNTPOS  # flags may change in MON: this one suits
    assert loop.to_cmd()["state"] == fp.STATE_CMD


def test_monitor_mode_only_mirrors(sim: HapticSimulator, core: KrcCore) -> None:
    q0 = sim.command()[0]
    loop = Loop(core, StubRemote(request=0))
    rec = loop.run(5, q=q0 + 0.05)
    assert loop.outcome == "mirrored"
    np.testing.assert_array_equal(sim.command()[0], q0)
    assert core.counts["mon_not_mirrored"] == 5 and core.counts["applied"] == 0
    np.testing.assert_allclose(rec["cmdJntPos"], q0, atol=1e-6)


def test_command_mode_moves_the_arm_and_reports_the_offset(sim: HapticSimulator,
                                                           core: KrcCore) -> None:
    loop = Loop(core)
    setpoint = loop.to_cmd()["cmdJntPos"].astype(float)
    target = setpoint + np.array([0, 0, 0, 0, 0, 0, 0.01])
    loop.run(1, q=target)
    assert loop.outcome == "applied"
    np.testing.assert_allclose(sim.command()[0], target, atol=1e-7)
    rec = loop.cycle(q=target)
    np.testing.assert_allclose(rec["cmdJntPos"], setpoint, atol=1e-6)  # the KRL's own
    np.testing.assert_allclose(rec["cmdJntPosFriOffset"], target - setpoint, atol=1e-6)
    sim.step(300)
    np.testing.assert_allclose(sim.joint_state()[0], target, atol=2e-3)


def test_damping_ratio_becomes_absolute_damping(sim: HapticSimulator, core: KrcCore) -> None:
    assert absolute_damping(0.7, 100.0, 0.25) == pytest.approx(7.0)  # 2 * 0.7 * sqrt(25)
    np.testing.assert_allclose(damping_ratio([7.0, 1.0], [100.0, 0.0], [0.25, 1.0]), [0.7, 0])
    loop = Loop(core)
    rec = loop.to_cmd()
    m_ii = np.diag(rec["massMatrix"].reshape(7, 7).astype(float))
    k = np.array([400.0, 350.0, 200.0, 120.0, 50.0, 30.0, 10.0])
    ratio = np.array([0.7, 0.5, 1.0, 0.0, 0.3, 0.7, 0.9])
    loop.run(1, stiffness=k, damping=ratio)
    assert loop.outcome == "applied"
    _, k_sim, d_sim = sim.command()
    np.testing.assert_allclose(k_sim, k)
    np.testing.assert_allclose(d_sim, 2.0 * ratio * np.sqrt(k * m_ii), rtol=1e-6)
    # joint 1 at home: M_11 = 1.12 kg m^2, so K = 400 and ratio 0.7 give 29.6 N m s/rad
    assert d_sim[0] == pytest.approx(2 * 0.7 * np.sqrt(400 * 1.1212), rel=1e-3)


@pytest.mark.parametrize(("answer", "reason"), [
    ({"q_delta": 0.2}, "jump"),  # more than max_step from the target in force
    ({"q_abs": 3.2}, "joint_limit"),
    ({"q_delta": float("nan")}, "not_finite"),
    ({"stiffness": STIFFNESS * 0 + 6000.0}, "stiffness"),
    ({"stiffness": -STIFFNESS}, "stiffness"),
    ({"damping": 1.5}, "damping"),
    ({"damping": -0.1}, "damping"),
    ({"stiffness": STIFFNESS * 0 + 2000.0, "damping": 1.0}, "damping_limit"),
    ({"torque": np.full(7, 1000.0)}, "torque"),
    ({"flags": fp.JNTPOS}, "flags_changed"),
])
def test_refused_command_drops_to_monitor_and_holds(sim: HapticSimulator, core: KrcCore,
                                                    answer: dict, reason: str) -> None:
    flags = fp.JOINT_IMPEDANCE_FLAGS | (fp.JNTTRQ if "torque" in answer else 0)
    loop = Loop(core, StubRemote(flags=flags))
    setpoint = loop.to_cmd()["cmdJntPos"].astype(float)
    good = setpoint + 0.01
    rec = loop.cycle(q=good)
    held = sim.command()
    kw = dict(answer)
    q = good.copy()
    if "q_delta" in kw:
        q[3] += kw.pop("q_delta")
    if "q_abs" in kw:
        q[0] = kw.pop("q_abs")
    loop.cycle(q=q, **kw)
    assert loop.outcome == reason
    assert core.counts[reason] == 1 and core.status()["drops"] == 1
    for a, b in zip(sim.command(), held, strict=True):
        np.testing.assert_array_equal(a, b)  # the last accepted command, held
    rec = loop.cycle(q=good)
    assert rec["state"] == fp.STATE_MON
    assert rec["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_OPENED
    np.testing.assert_allclose(rec["cmdJntPos"], good, atol=1e-6)  # offset folded in
    np.testing.assert_array_equal(rec["cmdJntPosFriOffset"], 0.0)
    assert loop.to_cmd()["state"] == fp.STATE_CMD  # the start request stands: CMD again
    assert core.counts["cmd_entries"] == 2


def test_interpolation_error_at_the_switch(core: KrcCore) -> None:
    loop = Loop(core)
    setpoint = loop.to_cmd()["cmdJntPos"].astype(float)
    loop.cycle(q=setpoint + 0.2)  # a remote that did not follow the KRC's setpoint
    assert loop.outcome == "jump" and core.state == fp.STATE_MON


def test_misses_in_command_mode_drop_to_monitor(core: KrcCore) -> None:
    loop = Loop(core)
    loop.to_cmd()
    loop.run(100)  # a full window
    assert loop.run(2, None)["state"] == fp.STATE_CMD
    assert loop.cycle()["quality"] == fp.OK  # two misses in 100: OK, still CMD
    loop.cycle(None)
    assert core.state == fp.STATE_CMD
    loop.run(3, None)
    rec = loop.cycle()
    assert rec["state"] == fp.STATE_MON and rec["quality"] == fp.UNACCEPTABLE
    assert core.counts["miss_streak"] == 1 and core.counts["misses"] == 6
    assert rec["missCounter"] == 6
    # PERFECT (<= 1 miss in 100) once the last miss but one (2 cycles back) left the window,
    # 99 packets on; CMD 20 PERFECT cycles after that (the start request stood throughout)
    start = loop.k
    loop.to_cmd()
    assert loop.k - start == 99 + 19


def test_late_answers_in_command_mode_drop_to_monitor(core: KrcCore) -> None:
    loop = Loop(core)
    loop.to_cmd()
    for _ in range(10):  # 6 ms answers: BAD once more than 5 % of the window is late
        rec = loop.cycle(0.006)
    assert rec["state"] == fp.STATE_MON and core.counts["quality"] == 1


def test_stop_and_close_requests(sim: HapticSimulator, core: KrcCore) -> None:
    loop = Loop(core)
    setpoint = loop.to_cmd()["cmdJntPos"].astype(float)
    loop.cycle(q=setpoint + 0.01)
    loop.cycle(q=setpoint + 0.01, request=fp.KRL_REQUEST_STOP)
    rec = loop.cycle(request=fp.KRL_REQUEST_STOP)
    assert rec["state"] == fp.STATE_MON and core.counts["stop_request"] == 1
    assert rec["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_OPENED
    np.testing.assert_allclose(sim.command()[0], setpoint + 0.01, atol=1e-7)
    assert loop.run(40, request=fp.KRL_REQUEST_STOP)["state"] == fp.STATE_MON
    assert core.status()["drops"] == 0
    loop.cycle(request=fp.KRL_REQUEST_CLOSE)
    last = loop.cycle(None)
    assert last["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_CLOSED
    assert not core.is_open and core.counts["closes"] == 1
    with pytest.raises(RuntimeError):
        core.measurement(1.0)
    core.open(2.0)
    rec = fp.decode_measurement(core.measurement(2.0))
    assert rec["sendSeqCount"] == 1 and rec["state"] == fp.STATE_MON
    assert rec["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_OPENED


def test_bad_datagrams_are_counted_and_change_nothing(core: KrcCore) -> None:
    loop = Loop(core, StubRemote(request=0))
    rec = loop.cycle(None)
    good = loop.remote.answer(rec)
    t = loop.k * PERIOD + FAST
    assert core.answer(t, good[:-4]) == "wrong_size"
    assert core.answer(t, good[:6] + b"\x06\x20" + good[8:]) == "wrong_id"
    assert core.answer(t, loop.remote.answer(rec, refl=int(rec["sendSeqCount"]) - 1)) == "stale"
    assert core.answer(t, good) == "mirrored"
    assert core.answer(t, good) == "duplicate"
    assert [core.counts[k] for k in ("wrong_size", "wrong_id", "stale", "duplicate")] == [1] * 4
    assert core.counts["answers"] == 1
    late = loop.remote.answer(loop.cycle(None))
    loop.cycle(None)
    assert core.answer(loop.k * PERIOD, late) == "stale"  # after the next packet: a miss
    assert core.counts["misses"] == 1


def test_config_is_checked() -> None:
    with pytest.raises(ValueError, match="period"):
        KrcConfig(period=0.2)
    with pytest.raises(ValueError):
        KrcConfig(perfect_latency=0.6, ok_latency=0.5)
    with pytest.raises(ValueError):
        KrcConfig(min_quality=fp.PERFECT, start_quality=fp.OK)
    cfg = KrcConfig.from_robot(settle_cycles=5)
    assert (cfg.period, cfg.max_step, cfg.settle_cycles) == (0.008, 0.15, 5)
