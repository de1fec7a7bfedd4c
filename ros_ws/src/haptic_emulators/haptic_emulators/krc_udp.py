"""KrcEmulator: an emulated KRC2 on a UDP socket, KrcCore's packets on the wire, with faults.

Like a KRC, it is the client: after friOpen it sends a measurement packet every period to
(address, remote_port) and takes the remote's answers on its own socket (bound to
(address, local_port); 0: an ephemeral port, see ``local_port``). Nothing blocks: the host's
real-time loop calls ``step(now)`` often (every physics step, 1 ms), and each call reads every
pending answer, then sends the measurement when a period is due. Sending runs on a fixed grid
(open time + k period); a call later than one whole period restarts the grid and is counted
(``overruns``).

Answer times. With ``kernel_timestamps`` (Linux SO_TIMESTAMPNS) an answer's time is when the
kernel received it, mapped onto the caller's clock (now - its age), so the quality the KRC
derives does not depend on how often ``step`` is called; ``now`` must then advance at wall-clock
rate. Otherwise, or where the kernel gives no stamp, it is the ``now`` of the step that reads it.

Faults (``KrcFaults``, ``set_faults``; random ones from a generator seeded with ``seed``):
``loss``: fraction of measurement packets not sent (the KRC counts their misses), ``delay``: s
added before sending (the answers come that much later: latency, then misses past one period),
``stopped``: the KRC stops (friClose, nothing sent, the arm holds) until cleared (friOpen),
``truncate``: fraction of packets cut short, ``wrong_id``: fraction sent with a wrong
datagramId. A close requested by the remote over the KRL block reopens after ``reopen_delay`` s
(an operator restarting the KRL program; inf: never).
"""

from __future__ import annotations

import ipaddress
import math
import random
import socket
import struct
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, replace

from haptic_drivers import fri_packets as fp

from .krc import Arm, KrcConfig, KrcCore

SO_TIMESTAMPNS = 35  # Linux (asm-generic and x86): not exported by Python's socket module
_TIMESPEC = struct.Struct("@qq")
RECV_BUFFER = 2048  # > any FRI datagram: an oversize one arrives whole enough to be refused
WRONG_ID = fp.COMMAND_ID  # what a wrong_id fault writes into datagramId


@dataclass(frozen=True)
class KrcFaults:
    """Faults on demand; all off by default."""

    loss: float = 0.0  # fraction of measurement packets not sent
    delay: float = 0.0  # s before each packet is sent
    stopped: bool = False  # the KRC sends nothing (friClose) while set
    truncate: float = 0.0  # fraction of packets cut short
    wrong_id: float = 0.0  # fraction of packets with a wrong datagramId

    def __post_init__(self) -> None:
        for name in ("loss", "truncate", "wrong_id"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be a fraction in [0, 1], got {v!r}")
        d = self.delay
        if not isinstance(d, (int, float)) or isinstance(d, bool) or not 0.0 <= d <= 1.0:
            raise ValueError(f"delay must be in [0, 1] s, got {d!r}")
        if not isinstance(self.stopped, bool):
            raise ValueError(f"stopped must be a bool, got {self.stopped!r}")


class KrcEmulator:
    """An emulated KRC on 127.0.0.1 (or any local address) over one MuJoCo arm."""

    def __init__(self, arm: Arm, *, address: str = "127.0.0.1", remote_port: int = 49938,
                 local_port: int = 0, period: float = 0.008, faults: KrcFaults | None = None,
                 config: KrcConfig | None = None, seed: int = 0, reopen_delay: float = 1.0,
                 kernel_timestamps: bool = True) -> None:
        try:
            ipaddress.ip_address(address)
        except ValueError as exc:
            raise ValueError(f"address must be an IP address, got {address!r}") from exc
        for name, port, low in (("remote_port", remote_port, 1), ("local_port", local_port, 0)):
            if not isinstance(port, int) or not low <= port <= 65535:
                raise ValueError(f"{name} must be an int in [{low}, 65535], got {port!r}")
        if not reopen_delay >= 0:
            raise ValueError(f"reopen_delay must be >= 0 s (inf: never), got {reopen_delay}")
        faults = faults or KrcFaults()
        if not isinstance(faults, KrcFaults):
            raise ValueError("faults must be a KrcFaults")
        config = replace(config or KrcConfig(), period=float(period))
        self.core = KrcCore(arm, config)
        self.address, self.remote_port = address, remote_port
        self.period = config.period
        self.faults = faults
        self.reopen_delay = float(reopen_delay)
        self._rng = random.Random(seed)
        self._queue: deque[tuple[float, bytes]] = deque()
        self._next_due: float | None = None
        self._reopen_at: float | None = -math.inf  # None: stays closed
        self._opened_once = False
        self.counts = dict.fromkeys(
            ("sent", "lost", "delayed", "truncated", "wrong_id", "send_errors", "recv_errors",
             "refused_icmp", "foreign", "received", "overruns", "reopens"), 0)
        family = socket.AF_INET6 if ":" in address else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.setblocking(False)
            self._sock.bind((address, local_port))
            self._stamps = False
            if kernel_timestamps and sys.platform.startswith("linux"):
                try:
                    self._sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
                    self._stamps = True
                except OSError:
                    pass
        except OSError:
            self._sock.close()
            raise
        self._closed = False

    @property
    def local_port(self) -> int:
        """The port the KRC sends from and listens on (the remote answers to it)."""
        return int(self._sock.getsockname()[1])

    # ------------------------------------------------------------------ faults
    def set_faults(self, **changes: object) -> KrcFaults:
        """Change some faults at runtime (ValueError, nothing changed, for an unknown name or
        a bad value); takes effect at the next step."""
        unknown = set(changes) - set(asdict(self.faults))
        if unknown:
            raise ValueError(f"unknown faults {sorted(unknown)}; known: "
                             f"{sorted(asdict(self.faults))}")
        self.faults = replace(self.faults, **changes)  # type: ignore[arg-type]
        return self.faults

    # ------------------------------------------------------------------ the loop's call
    def step(self, now: float) -> None:
        """Read every pending answer, then send the measurement if one is due."""
        if self._closed:
            raise RuntimeError("the emulator is closed")
        core = self.core
        if self.faults.stopped:
            if core.is_open:
                core.close(now)
                self._queue.clear()
            self._reopen_at = now  # friOpen again as soon as the fault is cleared
        elif not core.is_open and self._reopen_at is not None and now >= self._reopen_at:
            self._open(now)
        self._receive(now)
        if core.is_open and now >= self._next_due:
            packet = core.measurement(now)
            self._emit(now, packet)
            self._next_due += self.period
            if now - self._next_due >= self.period:
                self.counts["overruns"] += 1
                self._next_due = now + self.period
            if not core.is_open:  # the remote asked for friClose
                self._reopen_at = now + self.reopen_delay
        self._flush(now)

    def _open(self, now: float) -> None:
        if self._opened_once:
            self.counts["reopens"] += 1
        self.core.open(now)
        self._opened_once = True
        self._reopen_at = None
        self._next_due = now

    def _receive(self, now: float) -> None:
        sock, core = self._sock, self.core
        while True:
            try:
                data, ancillary, _flags, source = sock.recvmsg(RECV_BUFFER, 64)
            except BlockingIOError:
                return
            except ConnectionRefusedError:  # an ICMP error for an earlier send
                self.counts["refused_icmp"] += 1
                continue
            except OSError:
                self.counts["recv_errors"] += 1
                return
            self.counts["received"] += 1
            if source[0] != self.address:
                self.counts["foreign"] += 1
                continue
            core.answer(self._arrival(now, ancillary), data)

    def _arrival(self, now: float, ancillary: list) -> float:
        if self._stamps:
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(
                        payload) >= _TIMESPEC.size:
                    sec, nsec = _TIMESPEC.unpack_from(payload)
                    age = time.time() - (sec + nsec * 1e-9)
                    return now - min(max(age, 0.0), 1.0)
        return now

    def _emit(self, now: float, packet: bytes) -> None:
        f, rng = self.faults, self._rng
        if f.loss and rng.random() < f.loss:
            self.counts["lost"] += 1
            return
        if f.wrong_id and rng.random() < f.wrong_id:
            packet = packet[:6] + struct.pack("<H", WRONG_ID) + packet[8:]
            self.counts["wrong_id"] += 1
        if f.truncate and rng.random() < f.truncate:
            packet = packet[: rng.randrange(8, fp.MEASUREMENT_SIZE)]
            self.counts["truncated"] += 1
        if f.delay > 0.0:
            self._queue.append((now + f.delay, packet))
            self.counts["delayed"] += 1
            return
        self._send(packet)

    def _flush(self, now: float) -> None:
        queue = self._queue
        while queue and queue[0][0] <= now:
            self._send(queue.popleft()[1])

    def _send(self, packet: bytes) -> None:
        try:
            self._sock.sendto(packet, (self.address, self.remote_port))
            self.counts["sent"] += 1
        except ConnectionRefusedError:
            self.counts["refused_icmp"] += 1
        except OSError:
            self.counts["send_errors"] += 1

    # ------------------------------------------------------------------ reporting / end
    def status(self) -> dict[str, object]:
        """The core's status plus the ports, the faults (``fault_*``) and the wire's counters
        (``wire_*``), flat."""
        return {**self.core.status(), "local_port": self.local_port if not self._closed else 0,
                "remote": f"{self.address}:{self.remote_port}",
                **{f"fault_{k}": v for k, v in asdict(self.faults).items()},
                **{f"wire_{k}": v for k, v in self.counts.items()}, "queued": len(self._queue)}

    def close(self) -> None:
        """friClose and release the socket (idempotent)."""
        if self._closed:
            return
        self.core.close(time.monotonic())
        self._sock.close()
        self._closed = True
