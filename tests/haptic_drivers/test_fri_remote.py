"""FriRemote, the clock-free FRI remote: what reaches jntPos in each mode and quality, the
no-jump switch, holds, the damping conversion, the cmdFlags rule, the KRL handshake values,
sequence reflection and gap counting."""

from __future__ import annotations

import numpy as np
import pytest
from haptic_drivers import fri_packets as fp
from haptic_drivers.fri_remote import FriRemote, damping_ratio, parse_quality, refusal_reason

K = [300.0, 300.0, 150.0, 150.0, 60.0, 40.0, 20.0]
M_DIAG = np.array([1.2, 1.5, 0.5, 0.55, 0.1, 0.08, 0.05])
SETPOINT = np.array([0.1, -0.5, 0.05, 1.7, 0.0, -0.8, -1.5])
OFFSET = np.array([0.01, 0.0, 0.0, -0.02, 0.0, 0.0, 0.03])
MEASURED = SETPOINT + OFFSET + 0.004  # pushed a little off its setpoint
DRIVES_ON = 0x7F


def msr(seq: int, state: int = fp.STATE_MON, quality: int = fp.PERFECT,
        control: int = fp.JNT_IMP, power: int = DRIVES_ON, ack: int = fp.KRL_ACK_OPENED,
        measured: np.ndarray = MEASURED, t: float | None = None) -> np.void:
    ints = np.zeros(16, np.int32)
    ints[fp.KRL_ACK_INDEX] = ack
    return fp.decode_measurement(fp.encode_measurement(
        sendSeqCount=seq, state=state, quality=quality, control=control, power=power,
        intData=ints, msrJntPos=measured, cmdJntPos=SETPOINT, cmdJntPosFriOffset=OFFSET,
        massMatrix=np.diag(M_DIAG).reshape(-1), timestamp=seq * 0.008 if t is None else t))


class Run:
    """A remote fed one packet per 8 ms."""

    def __init__(self, **kw) -> None:
        self.r = FriRemote(K, **kw)
        self.seq, self.now = 0, 0.0

    def step(self, **kw) -> dict:
        self.seq, self.now = (self.seq + 1) & 0xFFFF, self.now + 0.008
        return self.r.answer(msr(self.seq, **kw), self.now)

    def command(self, q, k=None, d=None) -> None:
        self.r.command(np.asarray(q, float), k, d, self.now)


TARGET = MEASURED + 0.01


def f32(a) -> np.ndarray:
    return np.asarray(a, np.float32).astype(float)


MIRROR = f32(SETPOINT) + f32(OFFSET)  # cmdJntPos + cmdJntPosFriOffset as the packet holds them


def test_monitor_mode_mirrors_the_krc_even_with_a_command() -> None:
    run = Run()
    run.step()
    run.command(TARGET)
    out = run.step()
    np.testing.assert_allclose(out["jntPos"], MIRROR, rtol=0, atol=1e-7)
    assert out["cmdFlags"] == fp.JNTPOS | fp.JNTSTIFF | fp.JNTDAMP
    out = run.step(state=fp.STATE_CMD, power=0)  # drives off: mirror too
    np.testing.assert_allclose(out["jntPos"], MIRROR, atol=1e-7)


def test_the_switch_to_command_mode_sends_the_krcs_setpoint_until_a_fresh_command() -> None:
    run = Run()
    run.step()
    run.command(TARGET)  # before the switch: never sent
    out = run.step(state=fp.STATE_CMD)
    np.testing.assert_allclose(out["jntPos"], MIRROR, atol=1e-7)  # no jump at the switch
    out = run.step(state=fp.STATE_CMD)
    np.testing.assert_allclose(out["jntPos"], MIRROR, atol=1e-7)  # still no command
    run.command(TARGET)
    out = run.step(state=fp.STATE_CMD)
    np.testing.assert_allclose(out["jntPos"], TARGET)
    assert run.r.counts["cmd_entries"] == 1 and run.r.status()["commanding"] == "yes"


def commanding(**kw) -> Run:
    run = Run(**kw)
    run.step()
    run.step(state=fp.STATE_CMD)
    run.command(TARGET)
    assert np.allclose(run.step(state=fp.STATE_CMD)["jntPos"], TARGET)
    return run


def test_a_quality_drop_holds_the_measured_position_until_a_command_after_it() -> None:
    run = commanding()
    moved = MEASURED + 0.002
    out = run.step(state=fp.STATE_CMD, quality=fp.BAD, measured=moved)
    np.testing.assert_allclose(out["jntPos"], f32(moved))  # latched at the drop
    run.command(TARGET)  # during the drop: forgotten at the next bad packet
    out = run.step(state=fp.STATE_CMD, quality=fp.BAD, measured=MEASURED)
    np.testing.assert_allclose(out["jntPos"], f32(moved))  # still the latched hold
    out = run.step(state=fp.STATE_CMD, quality=fp.OK)  # recovered: OK is enough by default
    np.testing.assert_allclose(out["jntPos"], f32(moved))  # but no command since
    run.command(TARGET)
    np.testing.assert_allclose(run.step(state=fp.STATE_CMD, quality=fp.OK)["jntPos"], TARGET)
    assert run.r.counts["quality_holds"] == 1


def test_min_quality_perfect_holds_at_ok() -> None:
    run = commanding(min_quality="perfect")
    out = run.step(state=fp.STATE_CMD, quality=fp.OK)
    np.testing.assert_allclose(out["jntPos"], f32(MEASURED))
    with pytest.raises(ValueError, match="min_quality"):
        parse_quality("unacceptable")
    assert parse_quality("OK") == fp.OK


def test_another_strategy_holds() -> None:
    run = commanding()
    out = run.step(state=fp.STATE_CMD, control=fp.POSITION)
    np.testing.assert_allclose(out["jntPos"], f32(MEASURED))
    assert run.r.counts["strategy_holds"] == 1


def test_a_mode_change_forgets_the_command() -> None:
    run = commanding()
    np.testing.assert_allclose(run.step()["jntPos"], MIRROR, atol=1e-7)  # back to monitor
    out = run.step(state=fp.STATE_CMD)  # and in again: the setpoint, not the old target
    np.testing.assert_allclose(out["jntPos"], MIRROR, atol=1e-7)
    assert run.r.counts["mode_drops"] == 1 and run.r.counts["cmd_entries"] == 2


def test_hold_latches_the_measured_position() -> None:
    run = commanding()
    run.r.hold()
    out = run.step(state=fp.STATE_CMD)
    np.testing.assert_allclose(out["jntPos"], f32(MEASURED))
    out = run.step(state=fp.STATE_CMD, measured=MEASURED + 0.05)  # latched, not tracking
    np.testing.assert_allclose(out["jntPos"], f32(MEASURED))


def test_a_lost_link_forgets_the_command_and_refuses_new_ones() -> None:
    run = commanding()
    run.now += 0.2  # nothing for 0.2 s > link_timeout 0.1
    with pytest.raises(ValueError, match="no live link"):
        run.command(TARGET)
    out = run.step(state=fp.STATE_CMD)  # the link is back: the KRC's setpoint, no motion
    np.testing.assert_allclose(out["jntPos"], MIRROR, atol=1e-7)
    assert run.r.counts["link_losses"] == 1
    run.command(TARGET)  # a fresh command after the link came back moves again
    np.testing.assert_allclose(run.step(state=fp.STATE_CMD)["jntPos"], TARGET)


def test_flags_are_set_in_monitor_mode_only() -> None:
    run = Run()
    out = run.step(state=fp.STATE_CMD)  # met in command mode: flags never set
    assert out["cmdFlags"] == 0
    np.testing.assert_allclose(out["jntPos"], MIRROR, atol=1e-7)
    run.r.request_start()
    out = run.step(state=fp.STATE_CMD)
    assert out["intData"][fp.KRL_REQUEST_INDEX] == fp.KRL_REQUEST_STOP  # back to monitor
    out = run.step()
    assert out["cmdFlags"] == fp.JOINT_IMPEDANCE_FLAGS
    assert out["intData"][fp.KRL_REQUEST_INDEX] == fp.KRL_REQUEST_START  # then start again
    assert run.step(state=fp.STATE_CMD)["cmdFlags"] == fp.JOINT_IMPEDANCE_FLAGS  # kept


def test_handshake_values() -> None:
    run = Run()
    out = run.step()
    assert not out["intData"].any()  # nothing requested yet
    run.r.request_start()
    out = run.step()
    assert out["intData"][14] == 30 and out["intData"][15] == 10  # FRM_INT[15], FRM_INT[16]
    run.step(state=fp.STATE_CMD, ack=fp.KRL_ACK_STARTED)
    assert run.r.status()["krl_ack"] == "started"
    run.r.request_stop()
    out = run.step(state=fp.STATE_CMD, ack=fp.KRL_ACK_STARTED)
    assert out["intData"][15] == 20
    assert run.r.status()["krl_request"] == "stop"


def test_sequence_reflection_and_gaps() -> None:
    r = FriRemote(K)
    out = r.answer(msr(65534), 0.0)
    assert out["reflSeqCount"] == 65534
    out2 = r.answer(msr(65535), 0.008)
    assert out2["reflSeqCount"] == 65535 and out2["sendSeqCount"] == out["sendSeqCount"] + 1
    r.answer(msr(3), 0.016)  # 0, 1, 2 lost across the wrap
    r.answer(msr(2), 0.024)  # a late one
    assert r.counts["missed"] == 3 and r.counts["reordered"] == 1
    for _ in range(4):
        r.sent(0.0002)
    s = r.status()
    assert s["received"] == "4" and s["answered"] == "4"
    assert float(s["miss_rate"]) == pytest.approx(3 / 7, abs=1e-4)
    assert float(s["turnaround_p99_ms"]) == pytest.approx(0.2)
    assert s["fri_state"] == "monitor" and s["quality"] == "perfect"
    assert s["strategy"] == "joint impedance"


def test_damping_conversion() -> None:
    d = np.array([20.0, 20.0, 10.0, 10.0, 1.0, 1.0, 0.5])
    ratio = damping_ratio(d, np.array(K), M_DIAG)
    # D / (2 sqrt(K M)): joint 1: 20 / (2 sqrt(300 * 1.2)) = 20 / 37.947 = 0.52705
    assert ratio[0] == pytest.approx(0.527046, rel=1e-5)
    assert ratio[6] == pytest.approx(0.5 / (2 * np.sqrt(20 * 0.05)), rel=1e-12)  # 0.25
    np.testing.assert_array_equal(damping_ratio(np.zeros(7), np.zeros(7), M_DIAG), 0)
    run = commanding()
    run.command(TARGET, np.array(K), d)
    out = run.step(state=fp.STATE_CMD)
    np.testing.assert_allclose(out["jntDamping"], ratio)
    np.testing.assert_allclose(out["jntStiffness"], K)
    run.command(TARGET)  # empty gains keep them
    np.testing.assert_allclose(run.step(state=fp.STATE_CMD)["jntDamping"], ratio)


def test_default_gains_before_any_command() -> None:
    out = Run().step()
    np.testing.assert_allclose(out["jntStiffness"], K)
    np.testing.assert_allclose(out["jntDamping"], 0.7)  # KRL's default ratio


@pytest.mark.parametrize(("k", "d", "match"), [
    (K, [20, 20, 10, 10, 6.0, 1, 0.5], "joint 5.*ratio of 1.225"),  # 6 / (2 sqrt(60 * 0.1))
    ([300, 300, 150, 150, 0, 40, 20], [20, 20, 10, 10, 0.5, 1, 0.5], "joint 5.*stiffness 0"),
    (K, [20, 20, 10, 10, -1, 1, 0.5], "joint 5.*outside"),
])
def test_inexpressible_damping_is_refused_and_changes_nothing(k, d, match) -> None:
    run = commanding()
    before = run.step(state=fp.STATE_CMD)
    with pytest.raises(ValueError, match=match):
        run.command(TARGET + 0.01, np.array(k, float), np.array(d, float))
    out = run.step(state=fp.STATE_CMD)
    np.testing.assert_allclose(out["jntPos"], before["jntPos"])
    np.testing.assert_allclose(out["jntDamping"], before["jntDamping"])


def test_torque_without_its_flag_is_refused() -> None:
    run = commanding()
    with pytest.raises(ValueError, match="JNTTRQ"):
        run.r.command(TARGET, None, None, run.now, add_torque=np.ones(7))


def test_refusal_reasons() -> None:
    r = FriRemote(K)
    good = bytearray(fp.encode_measurement())
    assert refusal_reason(bytes(100)) == "size"
    assert refusal_reason(bytes(good[:6]) + b"\x05\x10" + bytes(good[8:])) == "id"
    assert refusal_reason(b"\x00" * 4 + b"\x10\x00" + bytes(good[6:])) == "packet_size"
    r.refuse("size")
    r.refuse("id")
    s = r.status()
    assert s["refused_size"] == "1" and s["refused_id"] == "1" and s["received"] == "0"
