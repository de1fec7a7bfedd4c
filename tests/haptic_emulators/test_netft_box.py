"""The emulated Net F/T box alone, driven with made-up times, read by a raw UDP client: the
stream, its counts, start/stop, netftapi2.xml, and each fault."""

from __future__ import annotations

import socket
import urllib.error
import urllib.request
from collections.abc import Iterator

import pytest
from haptic_drivers.netft_rdt import (
    CMD_SOFTWARE_BIAS,
    CMD_START_REALTIME,
    CMD_STOP,
    RdtStream,
    decode_record,
    encode_request,
    parse_netftapi2,
)
from haptic_emulators.netft_box import NetFtBox, NetFtFaults

F, T = (1.5, -2.25, 3.8), (0.01, -0.02, 0.003)
COUNTS = (1_500_000, -2_250_000, 3_800_000, 10_000, -20_000, 3_000)


@pytest.fixture
def box() -> Iterator[NetFtBox]:
    b = NetFtBox(rdt_port=0, http_port=0, rate=500.0)
    yield b
    b.close()


@pytest.fixture
def client(box: NetFtBox) -> Iterator[socket.socket]:
    c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    c.connect(("127.0.0.1", box.rdt_port))
    c.settimeout(0.05)
    yield c
    c.close()


def drain(c: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(c.recv(100))
        except TimeoutError:
            return out


def run(box: NetFtBox, t0: float, t1: float, step: float = 0.004,
        sink: tuple[socket.socket, list[bytes]] | None = None) -> None:
    """Tick the box from t0 to t1 (inclusive) every `step`; with `sink`, read the client as it
    goes (a second of records overflows a socket's default buffer)."""
    n = round((t1 - t0) / step)
    for i in range(n + 1):
        box.tick(t0 + i * step, F, T)
        if sink is not None:
            sink[0].setblocking(False)
            try:
                while True:
                    sink[1].append(sink[0].recv(100))
            except BlockingIOError:
                pass
            finally:
                sink[0].settimeout(0.05)


def start(box: NetFtBox, c: socket.socket, now: float, count: int = 0) -> None:
    c.send(encode_request(CMD_START_REALTIME, count))
    box.tick(now, F, T)


def test_streams_at_its_rate_with_the_wrench_in_counts(box, client) -> None:
    start(box, client, 0.0)
    run(box, 0.004, 0.1)
    recs = [decode_record(d) for d in drain(client)]
    assert len(recs) == 51  # due at k / 500 Hz for k = 0..50
    assert [r.rdt_sequence for r in recs] == list(range(1, 52))
    assert [r.ft_sequence for r in recs] == list(range(1, 52))
    assert all(r.status == 0 and r.counts == COUNTS for r in recs)
    st = box.status()
    assert st["streaming"] and st["sent"] == 51 and st["starts"] == 1
    assert st["client"] == client.getsockname()


def test_the_latest_wrench_goes_into_each_record(box, client) -> None:
    start(box, client, 0.0)
    box.tick(0.01, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0))  # 5 records due since the start
    recs = [decode_record(d) for d in drain(client)]
    assert recs[0].counts == COUNTS and len(recs) == 6
    assert all(r.counts == (0, 0, -1_000_000, 0, 0, 0) for r in recs[1:])


def test_sample_count_stop_and_a_new_stream(box, client) -> None:
    start(box, client, 0.0, count=5)
    run(box, 0.004, 0.1)
    assert [decode_record(d).rdt_sequence for d in drain(client)] == [1, 2, 3, 4, 5]
    assert not box.status()["streaming"]
    start(box, client, 0.2)
    run(box, 0.204, 0.21)
    client.send(encode_request(CMD_STOP))
    run(box, 0.212, 0.3)
    recs = [decode_record(d) for d in drain(client)]
    assert [r.rdt_sequence for r in recs] == [1, 2, 3, 4, 5, 6]  # numbered from 1 again
    assert [r.ft_sequence for r in recs] == [6, 7, 8, 9, 10, 11]  # the sample count goes on
    st = box.status()
    assert (st["streaming"], st["stops"], st["starts"]) == (False, 1, 2)


def test_bad_and_unsupported_requests_are_counted_and_start_nothing(box, client) -> None:
    client.send(b"\x43\x21\x00\x02\x00\x00\x00\x00")
    client.send(b"\x12\x34\x00\x02")
    client.send(encode_request(CMD_SOFTWARE_BIAS))
    run(box, 0.0, 0.05)
    assert drain(client) == []
    st = box.status()
    assert (st["bad_requests"], st["unsupported_requests"], st["streaming"]) == (2, 1, False)


def test_netftapi2_over_http() -> None:
    with NetFtBox(rdt_port=0, http_port=0, counts_per_force=2000, counts_per_torque=500,
                  force_unit="lbf", torque_unit="lbf-in", rate=125.0) as box:
        url = f"http://127.0.0.1:{box.http_port}"
        cal = parse_netftapi2(urllib.request.urlopen(f"{url}/netftapi2.xml?index=0",
                                                     timeout=2).read().decode())
        assert (cal.counts_per_force, cal.counts_per_torque) == (2000.0, 500.0)
        assert (cal.force_unit, cal.torque_unit, cal.rdt_rate) == ("lbf", "lbf-in", 125.0)
        with pytest.raises(urllib.error.HTTPError, match="404"):
            urllib.request.urlopen(f"{url}/index.html", timeout=2)
        assert box.status()["http_requests"] == 2
        c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        c.connect(("127.0.0.1", box.rdt_port))
        c.settimeout(0.05)
        start(box, c, 0.0)
        counts = decode_record(drain(c)[0]).counts
        c.close()
        assert counts == (674, -1012, 1709, 44, -89, 13)  # F / 4.448 N * 2000, T / 0.113 * 500
        assert cal.to_wrench(counts)[0][2] == pytest.approx(3.8, abs=cal.force_scale)


def test_no_http_when_asked() -> None:
    with NetFtBox(rdt_port=0, http=False) as box:
        assert box.http_port is None and box.status()["http_port"] is None


def test_loss_drops_records_and_the_gaps_say_how_many(box, client) -> None:
    box.set_faults(loss=0.2)
    start(box, client, 0.0)
    data: list[bytes] = []
    run(box, 0.004, 2.0, sink=(client, data))
    data += drain(client)
    st = box.status()
    assert len(data) + st["dropped"] == 1001 and 150 < st["dropped"] < 250
    stream = RdtStream()
    for d in data:
        stream.accept(d, 0.0)
    assert stream.lost == st["dropped"] - (1001 - stream.last_sequence)  # a lost tail: unseen


def test_reorder_swaps_neighbours_and_loses_nothing(box, client) -> None:
    box.faults = NetFtFaults(reorder=0.1)
    start(box, client, 0.0)
    data: list[bytes] = []
    run(box, 0.004, 1.0, sink=(client, data))
    data += drain(client)
    seqs = [decode_record(d).rdt_sequence for d in data]
    st = box.status()
    assert sorted(seqs) == list(range(1, 502)) and 20 < st["reordered"] < 80
    swaps = [i for i in range(len(seqs) - 1) if seqs[i] > seqs[i + 1]]
    assert len(swaps) == st["reordered"] and all(seqs[i] == seqs[i + 1] + 1 for i in swaps)
    stream = RdtStream()
    for d in data:
        stream.accept(d, 0.0)
    assert (stream.lost, stream.out_of_order) == (0, st["reordered"])


def test_delay_holds_each_record_back(box, client) -> None:
    box.set_faults(delay=0.05)
    start(box, client, 0.0)
    run(box, 0.004, 0.048)
    assert drain(client) == [] and box.status()["delayed"] == 25
    box.tick(0.05, F, T)  # the records due at 0 s then at 0 s .. 0.05 s - delay are out
    assert [decode_record(d).rdt_sequence for d in drain(client)] == [1]
    box.tick(0.061, F, T)
    assert [decode_record(d).rdt_sequence for d in drain(client)] == [2, 3, 4, 5, 6]


def test_silent_box_sends_nothing_and_speaks_again(box, client) -> None:
    start(box, client, 0.0)
    box.set_faults(silent=True)
    run(box, 0.004, 0.1)
    assert [decode_record(d).rdt_sequence for d in drain(client)] == [1]
    box.set_faults(silent=False)
    box.tick(0.102, F, T)
    assert [decode_record(d).rdt_sequence for d in drain(client)] == [52]  # numbers went on
    assert box.status()["silenced"] == 50


def test_ignore_start_and_status_word(box, client) -> None:
    box.set_faults(ignore_start=True)
    start(box, client, 0.0)
    run(box, 0.004, 0.05)
    assert drain(client) == [] and box.status()["ignored_starts"] == 1
    box.set_faults(ignore_start=False, status=0x40000000)
    start(box, client, 0.1)
    assert [decode_record(d).status for d in drain(client)] == [0x40000000]


def test_faults_are_validated_and_a_bad_one_changes_nothing(box) -> None:
    box.set_faults(loss=0.1)
    for kw, match in [({"loss": 1.5}, r"loss must be a fraction"),
                      ({"reorder": -0.1}, r"reorder must be a fraction"),
                      ({"delay": float("nan")}, r"delay must be in"),
                      ({"silent": 1}, r"silent must be a bool"),
                      ({"status": -1}, r"status must be a uint32"),
                      ({"jitter": 0.1}, r"unknown fault\(s\) \['jitter'\]")]:
        with pytest.raises(ValueError, match=match):
            box.set_faults(**kw)
    with pytest.raises(ValueError, match="NetFtFaults"):
        box.faults = {"loss": 0.5}
    assert box.faults == NetFtFaults(loss=0.1)


def test_bad_wrench_is_refused_before_anything_happens(box, client) -> None:
    start(box, client, 0.0)
    drain(client)
    with pytest.raises(ValueError, match="finite"):
        box.tick(0.1, (0.0, float("nan"), 0.0), T)
    with pytest.raises(ValueError, match="3 values"):
        box.tick(0.1, (0.0, 0.0), T)
    assert drain(client) == [] and box.status()["sent"] == 1


def test_saturation_holds_the_int32_limit_and_is_counted(box, client) -> None:
    client.send(encode_request(CMD_START_REALTIME, 1))
    box.tick(0.0, (3000.0, -3000.0, 0.0), T)
    [data] = drain(client)
    assert decode_record(data).counts == (2**31 - 1, -(2**31), 0, *COUNTS[3:])
    assert box.status()["saturated"] == 1


def test_send_raw_reaches_the_client_and_close_is_idempotent(box, client) -> None:
    assert not box.send_raw(b"x" * 35)  # nobody asked for a stream yet
    start(box, client, 0.0)
    drain(client)
    assert box.send_raw(b"x" * 35)
    assert drain(client) == [b"x" * 35]
    box.close()
    box.close()


def test_bad_construction_is_refused() -> None:
    with pytest.raises(ValueError, match="rate"):
        NetFtBox(rdt_port=0, http_port=0, rate=0.0)
    with pytest.raises(ValueError, match="unknown force unit"):
        NetFtBox(rdt_port=0, http_port=0, force_unit="stone")
    with NetFtBox(rdt_port=0, http_port=0) as a, pytest.raises(OSError):
        NetFtBox(rdt_port=a.rdt_port, http_port=0)
