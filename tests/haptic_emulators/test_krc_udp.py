"""KrcEmulator on 127.0.0.1 against a minimal remote (raw socket + fri_packets), in real time:
the period on the wire, answers reflected, CMD reached and the arm moved, every fault."""

from __future__ import annotations

import socket
import time
from collections import Counter
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from haptic_drivers import fri_packets as fp
from haptic_emulators.arm_physics import MujocoArm
from haptic_emulators.krc_udp import KrcEmulator, KrcFaults
from haptic_sim.simulator import HapticSimulator
from krc_stub import PERIOD, StubRemote

POLL = 0.0005  # s between loop passes (the lead's loop steps every 1 ms)


class Harness:
    """One real-time loop: the emulator stepped, the physics kept at wall time, the remote
    answering every packet at once with the stub's fields (``answer_kw``; ``answering``)."""

    def __init__(self, sim: HapticSimulator, **emulator: object) -> None:
        self.sim = sim
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.emu = KrcEmulator(MujocoArm(sim), remote_port=self.sock.getsockname()[1],
                               period=PERIOD, **emulator)
        self.stub = StubRemote()
        self.answer_kw: dict[str, object] = {}
        self.answering = True
        self.arrivals: list[float] = []
        self.records: list[np.void] = []
        self.errors: Counter[str] = Counter()
        self._t0: float | None = None

    def run(self, duration: float, until: Callable[[np.void], bool] | None = None) -> float:
        """Loop for `duration` s (or until `until(record)`); returns the time it took."""
        start = time.monotonic()
        if self._t0 is None:
            self._t0 = start
        while (now := time.monotonic()) - start < duration:
            self.emu.step(now)
            while self.sim.time < now - self._t0:
                self.sim.step(1)
            if self._serve() and until is not None and until(self.records[-1]):
                break
            time.sleep(POLL)
        return time.monotonic() - start

    def _serve(self) -> bool:
        got = False
        while True:
            try:
                data, source = self.sock.recvfrom(2048)
            except BlockingIOError:
                return got
            self.arrivals.append(time.monotonic())
            try:
                rec = fp.decode_measurement(data)
            except fp.FriPacketError as exc:
                self.errors["size" if "bytes" in str(exc) else "id"] += 1
                continue
            self.records.append(rec)
            got = True
            if self.answering:
                self.sock.sendto(self.stub.answer(rec, **self.answer_kw), source)

    def close(self) -> None:
        self.emu.close()
        self.sock.close()


@pytest.fixture(scope="module")
def shared_sim() -> HapticSimulator:
    return HapticSimulator(seed=0)


@pytest.fixture
def harness(shared_sim: HapticSimulator) -> Iterator[Harness]:
    shared_sim.reset()
    h = Harness(shared_sim)
    yield h
    h.close()


def in_cmd(rec: np.void) -> bool:
    return rec["state"] == fp.STATE_CMD


def test_packets_at_the_period_command_mode_and_motion(harness: Harness) -> None:
    h = harness
    took = h.run(1.0, until=in_cmd)
    assert in_cmd(h.records[-1]), h.emu.status()
    assert took < 0.6  # 30 cycles of 8 ms, and the loop's slack
    assert h.records[-1]["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_STARTED
    setpoint = h.records[-1]["cmdJntPos"].astype(float)
    target = setpoint + np.array([0, 0, 0, 0, 0.03, 0, 0.05])
    h.answer_kw = {"q": target}
    h.run(0.6)
    rec = h.records[-1]
    assert in_cmd(rec) and h.emu.core.counts["applied"] > 50
    np.testing.assert_allclose(rec["msrJntPos"], target, atol=3e-3)  # the arm went there
    np.testing.assert_allclose(rec["cmdJntPosFriOffset"], target - setpoint, atol=1e-6)
    seqs = np.array([int(r["sendSeqCount"]) for r in h.records])
    np.testing.assert_array_equal(np.diff(seqs), 1)
    # each packet reflects the answer to the one before (the stub numbers its answers 1, 2..)
    refl = np.array([int(r["reflSeqCount"]) for r in h.records])
    np.testing.assert_array_equal(refl[1:], np.arange(1, len(refl)))
    spacing = np.diff(h.arrivals)
    assert np.median(spacing) == pytest.approx(PERIOD, abs=5e-4)
    assert np.mean(spacing) == pytest.approx(PERIOD, rel=0.03)
    status = h.emu.status()
    assert status["wire_overruns"] == 0 and status["misses"] <= 2
    assert status["latency"] < PERIOD / 4 and status["state"] == "command"


def test_loss(harness: Harness) -> None:
    h = harness
    h.emu.set_faults(loss=0.5)
    h.run(0.5)
    wire, core = h.emu.counts, h.emu.core
    sent_by_core = core.counts["measurements"]
    assert 0.3 < wire["lost"] / sent_by_core < 0.7
    assert len(h.records) == wire["sent"] == sent_by_core - wire["lost"]
    assert max(np.diff([int(r["sendSeqCount"]) for r in h.records])) > 1  # gaps on the wire
    assert core.counts["misses"] >= wire["lost"] - 1
    assert h.records[-1]["quality"] == fp.UNACCEPTABLE
    assert h.records[-1]["state"] == fp.STATE_MON


@pytest.mark.parametrize(("fault", "count", "error"), [("wrong_id", "wrong_id", "id"),
                                                      ("truncate", "truncated", "size")])
def test_truncated_and_wrong_id_packets(harness: Harness, fault: str, count: str,
                                        error: str) -> None:
    h = harness
    h.emu.set_faults(**{fault: 1.0})
    h.run(0.2)
    assert not h.records and h.errors[error] == h.emu.counts[count] >= 20
    assert h.emu.core.counts["answers"] == 0
    h.emu.set_faults(**{fault: 0.0})
    h.run(0.1)
    assert h.records and h.records[-1]["sendSeqCount"] == h.emu.counts[count] + len(h.records)


def test_delay_drops_command_mode_to_monitor(harness: Harness) -> None:
    h = harness
    h.run(1.0, until=in_cmd)
    h.run(0.4)  # a full quality window in CMD
    assert in_cmd(h.records[-1])
    before = float(h.records[-1]["latency"])
    h.emu.set_faults(delay=0.005)  # answers 5 ms after the KRC sent: past 1/2 period
    h.run(0.3)
    core = h.emu.core
    assert h.records[-1]["state"] == fp.STATE_MON and core.counts["quality"] == 1
    assert h.records[-1]["quality"] == fp.BAD and core.counts["misses"] <= 2
    assert h.records[-1]["latency"] > before + 0.0015  # the window's mean, now mostly 5 ms
    assert h.emu.counts["delayed"] > 20


def test_stopped_krc_sends_nothing_then_opens_again(harness: Harness) -> None:
    h = harness
    h.run(1.0, until=in_cmd)
    h.emu.set_faults(stopped=True)
    h.run(0.02)
    n = len(h.arrivals)
    h.run(0.2)
    assert len(h.arrivals) == n  # nothing sent while stopped
    assert h.emu.status()["state"] == "off"
    h.emu.set_faults(stopped=False)
    h.run(0.1)
    rec = h.records[-1]
    assert rec["state"] == fp.STATE_MON and h.emu.core.counts["opens"] == 2
    assert int(h.records[-len(h.records) + n]["sendSeqCount"]) == 1  # a fresh friOpen
    assert h.run(1.0, until=in_cmd) < 0.6  # the remote's standing start request: CMD again


def test_close_request_then_reopen(shared_sim: HapticSimulator) -> None:
    shared_sim.reset()
    h = Harness(shared_sim, reopen_delay=0.3)
    try:
        h.run(0.1)
        h.stub.request = fp.KRL_REQUEST_CLOSE
        h.run(0.05)
        assert h.records[-1]["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_CLOSED
        assert h.emu.status()["state"] == "off"
        n = len(h.records)
        h.run(0.15)
        assert len(h.records) == n
        h.stub.request = 0
        h.run(0.3)
        assert len(h.records) > n and h.emu.counts["reopens"] == 1
        assert h.records[-1]["intData"][fp.KRL_ACK_INDEX] == fp.KRL_ACK_OPENED
    finally:
        h.close()


def test_faults_and_parameters_are_checked(harness: Harness, shared_sim) -> None:
    emu = harness.emu
    for bad in ({"loss": 1.5}, {"delay": -0.1}, {"delay": 2.0}, {"stopped": 1},
                {"truncate": "x"}, {"jitter": 0.1}):
        with pytest.raises(ValueError):
            emu.set_faults(**bad)
    assert emu.faults == KrcFaults()
    assert emu.set_faults(loss=0.1).loss == 0.1
    assert emu.local_port > 0
    arm = MujocoArm(shared_sim)
    for kw in ({"remote_port": 0}, {"local_port": 70000}, {"address": "localhost"},
               {"period": 0.5}, {"reopen_delay": -1.0}):
        with pytest.raises(ValueError):
            KrcEmulator(arm, **kw)
    emu.close()
    emu.close()
    with pytest.raises(RuntimeError):
        emu.step(0.0)
