"""FriBackend over real UDP on 127.0.0.1 against a fake KRC in the test (a socket sending
encoded measurement packets): the answers' bytes, refused datagrams, the newest-only rule,
a lost link, the start error and the stop handshake at close."""

from __future__ import annotations

import os
import socket
import threading
import time

import numpy as np
import pytest
from haptic_drivers import fri_packets as fp
from haptic_drivers.fri_backend import FriBackend

K = np.array([300.0, 300.0, 150.0, 150.0, 60.0, 40.0, 20.0])
M_DIAG = np.array([1.2, 1.5, 0.5, 0.55, 0.1, 0.08, 0.05])
SETPOINT = np.array([0.1, -0.5, 0.05, 1.7, 0.0, -0.8, -1.5], np.float32)
MEASURED = SETPOINT + np.float32(0.003)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FakeKrc:
    """The KRC side: sends measurement packets, reads the command packets back."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.seq = 0
        self.port = 0

    def send(self, state: int = fp.STATE_MON, quality: int = fp.PERFECT,
             measured: np.ndarray = MEASURED, ack: int = fp.KRL_ACK_OPENED, **kw) -> int:
        self.seq = (self.seq + 1) & 0xFFFF
        ints = np.zeros(16, np.int32)
        ints[fp.KRL_ACK_INDEX] = ack
        values = dict(sendSeqCount=self.seq, state=state, quality=quality, control=fp.JNT_IMP,
                      power=0x7F, intData=ints, msrJntPos=measured, cmdJntPos=SETPOINT,
                      msrJntTrq=np.arange(7.0), massMatrix=np.diag(M_DIAG).reshape(-1),
                      timestamp=self.seq * 0.008, desiredMsrSampleTime=0.008)
        values.update(kw)
        self.raw(fp.encode_measurement(**values))
        return self.seq

    def raw(self, data: bytes) -> None:
        self.sock.sendto(data, ("127.0.0.1", self.port))

    def answer(self) -> np.void:
        data, _ = self.sock.recvfrom(2048)
        return fp.decode_command(data)

    def no_answer(self) -> bool:
        self.sock.settimeout(0.05)
        try:
            self.sock.recvfrom(2048)
        except TimeoutError:
            return True
        finally:
            self.sock.settimeout(1.0)
        return False


@pytest.fixture
def krc():
    k = FakeKrc()
    yield k
    k.sock.close()


def connect(krc: FakeKrc, **params) -> FriBackend:
    """A backend on a free port, built while the fake KRC sends its first packets."""
    krc.port = free_port()
    box: dict = {}

    def build() -> None:
        box["b"] = FriBackend({"address": "127.0.0.1", "port": krc.port,
                               "connect_timeout": 2.0, **params}, K)

    th = threading.Thread(target=build)
    th.start()
    while th.is_alive():
        time.sleep(0.02)
        krc.send()
        th.join(0.02)
    backend = box["b"]
    while not krc.no_answer():  # the answers sent while connecting
        pass
    return backend


@pytest.fixture
def backend(krc):
    b = connect(krc)
    yield b
    b.stop_timeout = 0.0
    b.close()


def test_monitor_answers_mirror_and_reflect_the_sequence(krc, backend) -> None:
    seq = krc.send()
    state = backend.cycle(0.5)
    ans = krc.answer()
    assert int(ans["reflSeqCount"]) == seq and int(ans["packetSize"]) == 376
    assert int(ans["cmdFlags"]) == fp.JNTPOS | fp.JNTSTIFF | fp.JNTDAMP
    np.testing.assert_array_equal(ans["jntPos"], SETPOINT)  # cmdJntPos + offset 0
    np.testing.assert_array_equal(ans["jntStiffness"], K.astype(np.float32))
    assert list(ans["intData"][14:]) == [30, 10]  # the start request, joint impedance
    np.testing.assert_array_equal(state.position, MEASURED.astype(float))
    np.testing.assert_array_equal(state.effort, np.arange(7.0))
    assert abs(state.time - time.time()) < 0.5
    assert backend.mode == "hardware" and backend.state_rate == pytest.approx(125.0)


def test_velocity_comes_from_the_krcs_timestamps(krc, backend) -> None:
    krc.send(measured=MEASURED, timestamp=1.000)
    backend.cycle(0.5)
    krc.send(measured=MEASURED + np.float32(0.008), timestamp=1.008)
    state = backend.cycle(0.5)
    np.testing.assert_allclose(state.velocity, 1.0, rtol=1e-3)


def test_a_command_reaches_the_wire_in_command_mode_only(krc, backend) -> None:
    krc.send(state=fp.STATE_CMD, ack=fp.KRL_ACK_STARTED)
    backend.cycle(0.5)
    krc.answer()
    target = MEASURED.astype(float) + 0.01
    backend.apply(target, K, np.array([20.0, 20, 10, 10, 2, 1, 0.5]))
    krc.send(state=fp.STATE_CMD, ack=fp.KRL_ACK_STARTED)
    backend.cycle(0.5)
    ans = krc.answer()
    np.testing.assert_allclose(ans["jntPos"], target, rtol=1e-6)
    assert ans["jntDamping"][0] == pytest.approx(20 / (2 * np.sqrt(300 * 1.2)), rel=1e-6)
    krc.send()  # monitor again: mirrored, the command forgotten
    backend.cycle(0.5)
    np.testing.assert_array_equal(krc.answer()["jntPos"], SETPOINT)
    s = backend.status()
    assert s["fri_state"] == "monitor" and s["mode_drops"] == "1"


def test_garbage_is_refused_and_counted_and_the_valid_packet_still_answered(krc,
                                                                             backend) -> None:
    krc.raw(b"\x00" * 100)
    krc.raw(fp.encode_command())  # 376 bytes: a command is no measurement
    bad_id = bytearray(fp.encode_measurement())
    bad_id[6:8] = (0x1005).to_bytes(2, "little")
    krc.raw(bytes(bad_id))
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.sendto(fp.encode_measurement(sendSeqCount=9), ("127.0.0.1", krc.port))  # 2nd sender
    time.sleep(0.02)
    seq = krc.send()
    assert backend.cycle(0.5) is not None
    assert int(krc.answer()["reflSeqCount"]) == seq
    s = backend.status()
    assert (s["refused_size"], s["refused_id"], s["refused_source"]) == ("2", "1", "1")
    other.setblocking(False)
    with pytest.raises(BlockingIOError):
        other.recv(2048)  # the second sender got no answer
    other.close()


def test_only_the_newest_waiting_packet_is_answered(krc, backend) -> None:
    for _ in range(3):
        seq = krc.send()
    time.sleep(0.02)
    backend.cycle(0.5)
    assert int(krc.answer()["reflSeqCount"]) == seq
    assert krc.no_answer()
    s = backend.status()
    assert s["late"] == "2" and s["missed"] == "0"


def test_nothing_within_the_timeout_is_none(krc, backend) -> None:
    t0 = time.monotonic()
    assert backend.cycle(0.05) is None
    assert 0.04 < time.monotonic() - t0 < 0.5


def test_a_lost_link_forgets_the_command(krc, backend) -> None:
    krc.send(state=fp.STATE_CMD)
    backend.cycle(0.5)
    krc.answer()
    target = MEASURED.astype(float) + 0.01
    backend.apply(target, None, None)
    assert backend.cycle(0.15) is None  # nothing for 0.15 s > link_timeout 0.1
    with pytest.raises(ValueError, match="no live link"):
        backend.apply(target, None, None)
    krc.send(state=fp.STATE_CMD)
    backend.cycle(0.5)
    np.testing.assert_array_equal(krc.answer()["jntPos"], SETPOINT)  # no motion commanded
    s = backend.status()
    assert s["link_losses"] == "1" and s["link"] == "up"


def test_start_without_a_krc_is_a_clear_error() -> None:
    port = free_port()
    with pytest.raises(OSError, match=f"127.0.0.1:{port}.*friOpen"):
        FriBackend({"address": "127.0.0.1", "port": port, "connect_timeout": 0.1}, K)
    with pytest.raises(ValueError, match="min_quality"):
        FriBackend({"address": "127.0.0.1", "port": port, "min_quality": "great"}, K)
    with pytest.raises(ValueError, match="cycle_time"):
        FriBackend({"address": "127.0.0.1", "port": port, "cycle_time": 0.5}, K)


def test_close_asks_for_monitor_mode(krc) -> None:
    b = connect(krc)
    seen: list[int] = []
    stop = threading.Event()

    def krc_loop() -> None:  # in command mode until the stop request, then monitor
        state = fp.STATE_CMD
        while not stop.is_set():
            krc.send(state=state, ack=20 if state == fp.STATE_CMD else 10)
            try:
                req = int(krc.answer()["intData"][fp.KRL_REQUEST_INDEX])
            except TimeoutError:
                continue
            seen.append(req)
            if req == fp.KRL_REQUEST_STOP:
                state = fp.STATE_MON
            time.sleep(0.008)

    th = threading.Thread(target=krc_loop)
    th.start()
    try:
        b.cycle(0.5)
        t0 = time.monotonic()
        b.close()
        took = time.monotonic() - t0
    finally:
        stop.set()
        th.join()
    assert fp.KRL_REQUEST_STOP in seen and took < 0.4
    assert b.sock.fileno() == -1


def test_rt_priority_puts_the_answering_thread_on_sched_fifo(krc) -> None:
    with pytest.raises(ValueError, match="rt_priority"):
        FriBackend({"address": "127.0.0.1", "port": 0, "rt_priority": 100}, K)
    b = connect(krc, rt_priority=10)
    try:
        assert b.status()["rt_priority"] == "off"  # not yet: the constructor's thread
        policy: list = []

        def answer_twice() -> None:  # the shell's cycle thread
            for _ in range(2):
                krc.send()
                assert b.cycle(1.0) is not None
            policy.append(os.sched_getscheduler(0))

        th = threading.Thread(target=answer_twice)
        th.start()
        th.join(5)
        st = b.status()["rt_priority"]
        if st.startswith("refused"):  # no CAP_SYS_NICE here: the driver runs on, and says so
            assert policy == [os.SCHED_OTHER]
        else:
            assert st == "SCHED_FIFO 10" and policy == [os.SCHED_FIFO]
        assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the test's own thread: untouched
    finally:
        b.close()
