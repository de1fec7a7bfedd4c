"""FriBackend: the KUKA LWR4 over FRI 1.x (KRC2) as an ArmBackend of the arm-driver shell.

The KRC is the UDP client: it sends one 916-byte measurement packet per period (friOpen's,
robot.yaml's cycle_time) to the port this backend binds, and expects one 376-byte command
packet back, to the packet's source, before its next one. ``cycle`` blocks for that packet,
answers it at once (fri_remote.FriRemote decides the fields) and only then returns the state,
so the shell's publishing never delays an answer. Datagrams that are not measurement packets
(size, id, header packetSize, a second sender) are refused and counted, never half-read; when
several measurements are waiting (the loop was late) only the newest is answered and the
others are counted ``late``. Arrival times are the kernel's receive timestamps where the OS
gives them (SO_TIMESTAMPNS), so a late loop does not look like a lost link.

Start: the constructor waits up to ``connect_timeout`` for the first measurement (a clear
error naming the port otherwise: is the KRL program running friOpen?), answers it with the
KRL start request (command mode, joint impedance) and a mirrored position. ``close`` asks for
monitor mode (friStop) for up to ``stop_timeout`` while the KRC still talks, then closes the
socket.

``address`` is the bind address: on the robot PC the NIC of the robot network (the default
0.0.0.0 takes every interface); 127.0.0.1 for the emulated KRC and in tests. ``krc_address``
(optional) is the only sender accepted; empty: the first sender, again after a lost link.
"""

from __future__ import annotations

import math
import os
import select
import socket
import struct
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from . import fri_packets as fp
from .arm_backend import ArmState
from .fri_remote import FriRemote, refusal_reason

DEFAULTS: dict[str, object] = {
    "address": "0.0.0.0",  # bind address: the robot network's NIC on the robot PC
    "port": 49938,  # UDP port the KRC sends to (friSetup / the KRC's FRI config)
    "krc_address": "",  # the only sender accepted; empty: the first sender
    "cycle_time": 0.008,  # s, friOpen's period (robot.yaml cycle_time)
    "min_quality": "ok",  # bad | ok | perfect: commands reach the arm at this quality or better
    "link_timeout": 0.1,  # s without a measurement: the link is lost, the command forgotten
    "connect_timeout": 10.0,  # s to wait for the KRC's first measurement at start
    "stop_timeout": 0.5,  # s close() spends asking the KRC for monitor mode
    "max_damping_ratio": 1.0,  # FRI's normalised damping accepts [0, 1]
    "tactile_rate": 125.0,  # Hz: the Myrmex's frame rate, driver/info's tactile_rate
    "rt_priority": 0,  # 1-99: the answering thread runs SCHED_FIFO at it (0: the OS default)
}
RECV_SIZE = 2048  # larger than any FRI packet, so an oversized datagram is seen, not truncated
# Linux's SO_TIMESTAMPNS (asm-generic and x86: 35); Python's socket module does not export it
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform == "linux" else None)
_TIMESPEC = struct.Struct("@qq")


class FriBackend:
    """See the module docstring. Parameters: DEFAULTS."""

    mode = "hardware"
    clock = False
    lockstep = False
    carries_wrench = False  # netft_driver and ft_adapter publish it
    carries_tactile = False  # myrmex_driver and myrmex_adapter publish it

    def __init__(self, params: Mapping[str, object], stiffness: np.ndarray,
                 logger: Any = None) -> None:
        p = {**DEFAULTS, **params}
        unknown = set(p) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown FRI parameters {sorted(unknown)}")
        self.cycle_time = float(p["cycle_time"])  # type: ignore[arg-type]
        if not 0.001 <= self.cycle_time <= 0.1:
            raise ValueError(f"cycle_time must be in [0.001, 0.1] s (friOpen 1-100 ms), got "
                             f"{p['cycle_time']}")
        self.state_rate = 1.0 / self.cycle_time
        self.tactile_rate = _positive(p, "tactile_rate")
        self.connect_timeout = _positive(p, "connect_timeout")
        self.rt_priority = int(p["rt_priority"])  # type: ignore[call-overload]
        if not 0 <= self.rt_priority <= 99:
            raise ValueError(f"rt_priority must be 0 (off) or a SCHED_FIFO priority 1-99, got "
                             f"{p['rt_priority']}")
        self._rt_pending = self.rt_priority > 0
        self.rt_status = "off"
        self.stop_timeout = _positive(p, "stop_timeout", allow_zero=True)
        port = int(p["port"])  # type: ignore[call-overload]
        if not 0 <= port < 65536:
            raise ValueError(f"port must be in 0..65535 (0: any free port), got {port}")
        self.core = FriRemote(stiffness, str(p["min_quality"]), _positive(p, "link_timeout"),
                              float(p["max_damping_ratio"]))  # type: ignore[arg-type]
        self._krc_host = str(p["krc_address"]).strip() or None
        self._source: tuple[str, int] | None = None
        self._log = logger
        self.send_errors = 0
        self._rec = np.zeros(1, dtype=fp.COMMAND_DTYPE)
        self._rec["packetSize"], self._rec["datagramId"] = fp.COMMAND_SIZE, fp.COMMAND_ID
        self._state: ArmState | None = None
        self._logged_state: tuple[int, bool] | None = None
        self._krc_time: float | None = None  # the KRC's timestamp of the last state
        self._last_time = -math.inf
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((str(p["address"]), port))
            self.address = self.sock.getsockname()
            self.sock.setblocking(False)
            self._kernel_stamps = _SO_TIMESTAMPNS is not None
            if self._kernel_stamps:
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
            self.core.request_start()  # the stack is starting: ask for command mode
            if self.cycle(self.connect_timeout) is None:
                raise OSError(f"no FRI measurement packet on {p['address']}:{port} within "
                              f"{self.connect_timeout:g} s (is the KRL program running "
                              "friOpen, sending to this host and port?)")
        except BaseException:
            self.sock.close()
            raise

    # ------------------------------------------------------------------ ArmBackend
    def measured(self) -> np.ndarray:
        q = self.core.measured()
        return np.zeros(fp.LBR_MNJ) if q is None else q

    def apply(self, q: np.ndarray, stiffness: np.ndarray | None,
              damping: np.ndarray | None) -> None:
        self.core.command(q, stiffness, damping, time.monotonic())

    def hold(self) -> None:
        self.core.hold()

    def state(self) -> ArmState:
        assert self._state is not None  # the constructor waited for the first measurement
        return self._state

    def status(self) -> dict[str, str]:
        out = self.core.status()
        out["send_errors"] = str(self.send_errors)
        out["krc_source"] = f"{self._source[0]}:{self._source[1]}" if self._source else "none"
        out["kernel_timestamps"] = "yes" if self._kernel_stamps else "no"
        out["rt_priority"] = self.rt_status
        return out

    def attach(self, node: Any, shell: Any) -> None:
        """Nothing of its own: the shell's interfaces are the whole face."""

    def cycle(self, timeout: float) -> ArmState | None:
        """Wait up to timeout s for the next measurement packet, answer it, return its state;
        None when no valid one came (the link check runs then too)."""
        if self._rt_pending and self._state is not None:  # the shell's cycle thread, running
            self._rt_pending = False
            self._enter_realtime()
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            newest = self._read_pending()
            if newest is not None:
                return self._answer(*newest)
            left = deadline - time.monotonic()
            if left <= 0:
                if not self.core.check_link(time.monotonic()):
                    self._source = None
                return None
            select.select([self.sock], [], [], left)

    def _enter_realtime(self) -> None:
        """SCHED_FIFO for the calling thread (Linux: pid 0 is the thread), which answers the
        KRC; threads started before keep their policy. Refused (no CAP_SYS_NICE, no rtprio
        limit): a warning that says how, and the driver runs on."""
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.rt_priority))
            self.rt_status = f"SCHED_FIFO {self.rt_priority}"
        except (OSError, AttributeError) as exc:
            self.rt_status = f"refused: {exc}"
            if self._log is not None:
                self._log.warning(f"rt_priority {self.rt_priority} refused ({exc}): the answers "
                                  "run at normal priority; allow it with an rtprio limit "
                                  "(/etc/security/limits.conf: @realtime - rtprio 99) or "
                                  "CAP_SYS_NICE")

    def close(self) -> None:
        """Ask the KRC for monitor mode while it talks (up to stop_timeout), then close."""
        if self.sock.fileno() < 0:
            return
        try:
            self.core.request_stop()
            deadline = time.monotonic() + self.stop_timeout
            while self.core.link_up and time.monotonic() < deadline:
                if self.cycle(min(2 * self.cycle_time, deadline - time.monotonic())) is None:
                    continue
                m = self.core.last
                if int(m["state"]) != fp.STATE_CMD and int(
                        m["intData"][fp.KRL_ACK_INDEX]) != fp.KRL_ACK_STARTED:
                    break
        finally:
            self.sock.close()

    # ------------------------------------------------------------------ UDP
    def _recv(self) -> tuple[bytes, tuple[str, int], float] | None:
        """One waiting datagram with its arrival (wall time), or None."""
        try:
            if self._kernel_stamps:
                data, anc, _flags, src = self.sock.recvmsg(RECV_SIZE, 64)
                for level, kind, payload in anc:
                    if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and \
                            len(payload) >= _TIMESPEC.size:
                        sec, nsec = _TIMESPEC.unpack_from(payload)
                        return data, src, sec + nsec * 1e-9
                return data, src, time.time()
            data, src = self.sock.recvfrom(RECV_SIZE)
            return data, src, time.time()
        except (BlockingIOError, InterruptedError):
            return None

    def _read_pending(self) -> tuple[np.void, tuple[str, int], float] | None:
        """Read every waiting datagram; the newest valid measurement (older valid ones are
        taken as received but unanswered: late), refusing and counting the rest."""
        newest = None
        while (got := self._recv()) is not None:
            data, src, arrival = got
            if self._source is not None and not self.core.check_link(self._monotonic(arrival)):
                self._source = None  # a lost link: the next sender may be a restarted KRC
            if (self._krc_host is not None and src[0] != self._krc_host) or (
                    self._source is not None and src != self._source):
                self.core.refuse("source")
                continue
            try:
                msr = fp.decode_measurement(data)
            except fp.FriPacketError:
                self.core.refuse(refusal_reason(data))
                continue
            if newest is not None:
                self.core.skip(newest[0], self._monotonic(newest[2]))
            newest = (msr, src, arrival)
        return newest

    def _answer(self, msr: np.void, src: tuple[str, int], arrival: float) -> ArmState:
        values = self.core.answer(msr, self._monotonic(arrival))
        self._log_state(msr)
        self._source = src
        rec = self._rec
        for name, value in values.items():
            rec[name] = value
        try:
            self.sock.sendto(rec.tobytes(), src)
        except OSError as exc:
            self.send_errors += 1
            if self._log is not None:
                self._log.error(f"FRI answer to {src} not sent: {exc}",
                                throttle_duration_sec=1.0)
        else:
            self.core.sent(time.time() - arrival)
        return self._make_state(msr, arrival)

    def _log_state(self, msr: np.void) -> None:
        """Log each change of the FRI state (the operator waits for command mode: before it,
        the answers mirror the KRC and no command moves the arm)."""
        state, drives = int(msr["state"]), int(msr["power"]) != 0
        if (state, drives) == self._logged_state:
            return
        self._logged_state = (state, drives)
        if self._log is not None:
            name = fp.STATE_NAMES.get(state, str(state))
            quality = fp.QUALITY_NAMES.get(int(msr["quality"]), str(int(msr["quality"])))
            what = "commands reach the arm" if state == fp.STATE_CMD and drives else \
                "the answers mirror the KRC, commands are held"
            self._log.info(f"FRI {name} mode, drives {'on' if drives else 'off'} (quality "
                           f"{quality}): {what}")

    def _monotonic(self, wall: float) -> float:
        """A wall-clock arrival on the monotonic clock the core and apply() share."""
        return time.monotonic() - max(0.0, time.time() - wall)

    def _make_state(self, msr: np.void, arrival: float) -> ArmState:
        q = msr["msrJntPos"].astype(float)
        krc_t = float(msr["timestamp"])
        velocity = np.zeros(fp.LBR_MNJ)
        prev = self._state
        if prev is not None and self._krc_time is not None:
            dt = krc_t - self._krc_time
            if 0 < dt <= self.core.link_timeout:  # the KRC's clock: no network jitter in it
                velocity = (q - prev.position) / dt
        self._krc_time = krc_t
        t = max(arrival, self._last_time + 1e-6)  # stamps never go back, whatever NTP does
        self._last_time = t
        self._state = ArmState(time=t, position=q, velocity=velocity,
                               effort=msr["msrJntTrq"].astype(float))
        return self._state


def _positive(p: Mapping[str, object], key: str, allow_zero: bool = False) -> float:
    v = float(p[key])  # type: ignore[arg-type]
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{key} must be {'>= 0' if allow_zero else '> 0'}, got {p[key]}")
    return v
