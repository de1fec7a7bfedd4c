"""Net F/T RDT: bytes against hand-written big-endian strings, netftapi2.xml and its units,
the receiver's accounting of lost, late and malformed records, the start watchdog."""

from __future__ import annotations

import pytest
from haptic_drivers.netft_rdt import (
    CMD_SOFTWARE_BIAS,
    CMD_START_REALTIME,
    CMD_STOP,
    Calibration,
    RdtError,
    RdtStream,
    Record,
    StartWatchdog,
    decode_record,
    decode_request,
    encode_record,
    encode_request,
    format_netftapi2,
    parse_netftapi2,
)

# rdt_sequence 1, ft_sequence 0xABCD, status 0, Fx 1e6, Fy -1, Fz -1e6, Tx 2, Ty int32 max,
# Tz int32 min: written out byte by byte from the manual's layout
RECORD_BYTES = bytes.fromhex(
    "00000001" "0000abcd" "00000000"
    "000f4240" "ffffffff" "fff0bdc0"
    "00000002" "7fffffff" "80000000")
RECORD = Record(1, 0xABCD, 0, (1_000_000, -1, -1_000_000, 2, 2**31 - 1, -(2**31)))


def rec(seq: int, status: int = 0) -> bytes:
    return encode_record(Record(seq, seq, status, (0, 0, 0, 0, 0, 0)))


# ------------------------------------------------------------------------------ bytes
def test_requests_are_big_endian_header_command_count() -> None:
    assert encode_request(CMD_START_REALTIME) == b"\x12\x34\x00\x02\x00\x00\x00\x00"
    assert encode_request(CMD_STOP) == b"\x12\x34\x00\x00\x00\x00\x00\x00"
    assert encode_request(CMD_SOFTWARE_BIAS, 0x01020304) == b"\x12\x34\x00\x42\x01\x02\x03\x04"
    assert encode_request(CMD_START_REALTIME, 10) == b"\x12\x34\x00\x02\x00\x00\x00\x0a"
    assert decode_request(b"\x12\x34\x00\x02\x00\x00\x01\x00") == (CMD_START_REALTIME, 256)
    with pytest.raises(RdtError, match="header 0x4321"):
        decode_request(b"\x43\x21\x00\x02\x00\x00\x00\x00")
    with pytest.raises(RdtError, match="7 bytes"):
        decode_request(b"\x12\x34\x00\x02\x00\x00\x00")
    with pytest.raises(RdtError, match="out of range"):
        encode_request(0x10000)


def test_record_decodes_and_encodes_the_hand_written_bytes() -> None:
    assert len(RECORD_BYTES) == 36
    assert decode_record(RECORD_BYTES) == RECORD
    assert encode_record(RECORD) == RECORD_BYTES


@pytest.mark.parametrize("size", [0, 8, 35, 37, 72])
def test_records_of_the_wrong_size_are_refused(size: int) -> None:
    with pytest.raises(RdtError, match=f"record of {size} bytes, expected 36"):
        decode_record((RECORD_BYTES * 3)[:size])


def test_counts_beyond_int32_are_refused_not_wrapped() -> None:
    with pytest.raises(RdtError, match="out of range"):
        encode_record(Record(1, 1, 0, (2**31, 0, 0, 0, 0, 0)))


# ------------------------------------------------------------------------------ calibration
BOX_XML = """<?xml version="1.0" encoding="utf-8"?>
<netft>
<setserial>FT12345</setserial><setcfgsel>0</setcfgsel>
<cfgnam>Config #1</cfgnam><cfgcalsel>0</cfgcalsel>
<cfgcpf>{cpf}</cfgcpf><cfgcpt>{cpt}</cfgcpt>
<scfgfu>{fu}</scfgfu><scfgtu>{tu}</scfgtu>
<comrdte>1</comrdte><comrdtrate>1000</comrdtrate>
</netft>"""


def xml(cpf: str = "1000000", cpt: str = "1000000", fu: str = "N", tu: str = "Nm") -> str:
    return BOX_XML.format(cpf=cpf, cpt=cpt, fu=fu, tu=tu)


def test_netftapi2_in_newtons() -> None:
    cal = parse_netftapi2(xml())
    assert (cal.counts_per_force, cal.counts_per_torque, cal.rdt_rate) == (1e6, 1e6, 1000.0)
    force, torque = cal.to_wrench((1_500_000, -2_250_000, 3_800_000, 10_000, -20_000, 1))
    assert force == pytest.approx((1.5, -2.25, 3.8), abs=1e-12)
    assert torque == pytest.approx((0.01, -0.02, 1e-6), abs=1e-12)


@pytest.mark.parametrize(("unit", "n_per_unit"), [
    ("N", 1.0), ("kN", 1000.0), ("lbf", 4.4482216152605), ("klbf", 4448.2216152605),
    ("g", 0.00980665), ("kg", 9.80665), (" lbf ", 4.4482216152605)])
def test_force_units_convert_to_newtons(unit: str, n_per_unit: float) -> None:
    cal = parse_netftapi2(xml(cpf="2000", fu=unit))
    assert cal.to_wrench((2000, 0, -4000, 0, 0, 0))[0] == pytest.approx(
        (n_per_unit, 0.0, -2 * n_per_unit), rel=1e-12)


@pytest.mark.parametrize(("unit", "nm_per_unit"), [
    ("Nm", 1.0), ("N-m", 1.0), ("N-mm", 0.001), ("Nmm", 0.001), ("kN-m", 1000.0),
    ("lbf-in", 0.1129848290276167), ("lbf-ft", 1.3558179483314004),
    ("kgf-cm", 0.0980665), ("kg-cm", 0.0980665)])
def test_torque_units_convert_to_newton_metres(unit: str, nm_per_unit: float) -> None:
    cal = parse_netftapi2(xml(cpt="500", tu=unit))
    assert cal.to_wrench((0, 0, 0, 500, 0, 1000))[1] == pytest.approx(
        (nm_per_unit, 0.0, 2 * nm_per_unit), rel=1e-12)


@pytest.mark.parametrize(("doc", "match"), [
    (xml(fu="furlong"), "unknown force unit 'furlong'"),
    (xml(tu="ft-poundal"), "unknown torque unit 'ft-poundal'"),
    (xml(cpf="0"), r"<cfgcpf> must be a number > 0, got '0'"),
    (xml(cpt="-5"), r"<cfgcpt> must be a number > 0, got '-5'"),
    (xml(cpf="lots"), "<cfgcpf> must be a number"),
    (xml().replace("<scfgtu>Nm</scfgtu>", ""), r"no <scfgtu> \(torque unit\)"),
    (xml().replace("<cfgcpf>1000000</cfgcpf>", "<cfgcpf></cfgcpf>"), "no <cfgcpf>"),
    ("<html>404</html", "not XML"),
])
def test_bad_netftapi2_is_refused_naming_the_field(doc: str, match: str) -> None:
    with pytest.raises(RdtError, match=match):
        parse_netftapi2(doc)


def test_rate_is_optional_and_the_emulated_document_round_trips() -> None:
    assert parse_netftapi2(xml().replace("<comrdtrate>1000</comrdtrate>", "")).rdt_rate is None
    cal = Calibration(1_000_000, 2000, "lbf", "lbf-in", 125.0)
    text = format_netftapi2(cal)
    assert "<cfgcpf>1000000</cfgcpf>" in text and "<comrdtrate>125</comrdtrate>" in text
    assert parse_netftapi2(text) == cal
    assert cal.to_counts((4.4482216152605, 0, 0), (0.1129848290276167, 0, 0)) == (
        1_000_000, 0, 0, 2000, 0, 0)


# ------------------------------------------------------------------------------ accounting
def feed(stream: RdtStream, seqs: list[int], t0: float = 0.0) -> list[int]:
    out = []
    for i, s in enumerate(seqs):
        r = stream.accept(rec(s), t0 + 0.002 * i)
        if r is not None:
            out.append(r.rdt_sequence)
    return out


def test_gaps_count_lost_records() -> None:
    s = RdtStream()
    assert feed(s, [1, 2, 3, 7, 8, 10]) == [1, 2, 3, 7, 8, 10]
    st = s.stats(1.0)
    assert (st.received, st.lost, st.out_of_order, st.bad_size) == (6, 4, 0, 0)


def test_late_and_duplicate_records_are_dropped_and_a_late_one_is_not_lost() -> None:
    s = RdtStream()
    assert feed(s, [21, 22, 24, 23, 25, 25, 26, 22]) == [21, 22, 24, 25, 26]
    st = s.stats(1.0)
    assert (st.received, st.lost, st.out_of_order) == (5, 0, 3)  # 23 late, 25 and 22 twice


def test_a_low_number_reads_as_a_restart() -> None:
    s = RdtStream()
    assert feed(s, [1, 2, 4, 3]) == [1, 2, 4, 3]  # 3 among the first: a new stream's start
    assert s.stats(1.0).stream_restarts == 1


def test_sequence_wraps_without_loss() -> None:
    s = RdtStream()
    assert feed(s, [2**32 - 2, 2**32 - 1, 0, 1, 2**32 - 1]) == [2**32 - 2, 2**32 - 1, 0, 1]
    st = s.stats(1.0)
    assert (st.lost, st.out_of_order, st.stream_restarts) == (0, 1, 0)


def test_a_new_stream_restarts_the_count() -> None:
    s = RdtStream()
    feed(s, list(range(1, 3001)))
    assert feed(s, [1, 2, 3]) == [1, 2, 3]  # a new start: its stream is numbered from 1
    assert feed(s, [*list(range(4, 41)), 30]) == list(range(4, 41))  # 30: late
    assert feed(s, [2000, 900]) == [2000, 900]  # 1100 back, beyond the window: a reboot
    assert feed(s, [901, 2, 3]) == [901, 2, 3]  # a start re-sent while streaming
    st = s.stats(10.0)
    assert (st.received, st.out_of_order, st.stream_restarts) == (3045, 1, 3)
    assert st.lost == 2000 - 40 - 1


def test_bad_sizes_are_counted_and_change_nothing_else() -> None:
    s = RdtStream()
    feed(s, [1, 2])
    assert s.accept(rec(3)[:35], 1.0) is None
    assert s.accept(rec(3) + b"\x00", 1.0) is None
    assert s.last_sequence == 2 and s.last_time == pytest.approx(0.002)
    assert feed(s, [3]) == [3]
    st = s.stats(1.0)
    assert (st.received, st.bad_size, st.lost) == (3, 2, 0)


def test_status_words_are_counted_and_the_record_kept() -> None:
    s = RdtStream()
    assert s.accept(rec(1), 0.0) is not None
    r = s.accept(rec(2, status=0x80010000), 0.001)
    assert r is not None and r.status == 0x80010000
    s.accept(rec(3), 0.002)
    st = s.stats(1.0)
    assert (st.status_errors, st.last_status) == (1, 0x80010000)


def test_rate_is_measured_between_stats_calls_and_age_from_the_last_record() -> None:
    s = RdtStream()
    assert s.stats(0.0).rate_hz == 0.0 and s.age(0.0) is None
    for i in range(500):  # 500 Hz over 1 s
        s.accept(rec(i + 1), 0.002 * i)
    assert s.stats(1.0).rate_hz == pytest.approx(500.0)
    assert s.stats(2.0).rate_hz == 0.0
    assert s.age(2.0) == pytest.approx(2.0 - 0.998)


# ------------------------------------------------------------------------------ watchdog
def test_start_is_retried_then_slowly_and_a_stale_stream_restarts() -> None:
    w = StartWatchdog(timeout=0.25, start_period=0.1, start_retries=3, slow_period=1.0)
    sent = [t / 100 for t in range(0, 300, 5) if w.poll(t / 100, None)]
    assert sent == [0.0, 0.1, 0.2, 1.2, 2.2]  # 3 quick tries, then one per second
    assert w.given_up(2.95) and w.starts == 5 and w.restarts == 0
    assert not w.poll(3.0, 2.99) and not w.outage and not w.given_up(3.0)  # a record came
    assert not w.poll(3.2, 3.0) and not w.stale(3.2, 3.0)
    assert w.stale(3.3, 3.0) and w.poll(3.3, 3.0)  # stale: a new outage, a start at once
    assert w.restarts == 1 and w.tries == 1 and not w.poll(3.35, 3.0) and w.poll(3.4, 3.0)
    assert not w.poll(3.45, 3.42)  # records again
    assert (w.outage, w.starts, w.restarts) == (False, 7, 1)
    with pytest.raises(ValueError, match="start_retries"):
        StartWatchdog(0.25, 0.1, 0)
