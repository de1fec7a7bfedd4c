"""An emulated ATI Net F/T box: RDT over UDP and its netftapi2.xml over HTTP, on 127.0.0.1.

The box streams what the world's F/T sensor reads: the owner's real-time loop calls
`tick(now, force, torque)` every few ms with the current wrench (N, N m, sensor frame) and the
box answers the requests that came in since the last tick and sends the records due since then
at `rate` Hz, each carrying the latest wrench in counts. As the real box: a start request
(0x0002) from any address starts a stream to that address (a new one, rdt_sequence from 1,
for every start), with a sample count of 0 until a stop (0x0000), otherwise that many records;
ft_sequence counts every sample and never restarts. HTTP (a ThreadingHTTPServer in a daemon
thread) serves /netftapi2.xml with the calibration; the RDT socket is non-blocking, so a tick
never waits.

Faults (`NetFtFaults`, settable while running: `box.faults = ...` or `set_faults(**kw)`):
records dropped (`loss`, a fraction), held back (`delay`, s), adjacent ones swapped
(`reorder`, a fraction of records sent after their successor), nothing sent at all (`silent`:
the records still consume sequence numbers, requests are still served), start requests ignored
(`ignore_start`), a status word other than 0 (`status`). The randomness is seeded: a run is
repeatable. Counts come out of range only past +-2147 N at the default 1e6 counts per N; such a
value is held at the int32 limit (a saturated gauge) and counted.
"""

from __future__ import annotations

import dataclasses
import math
import random
import socket
import threading
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from haptic_drivers.netft_rdt import (
    CMD_START_REALTIME,
    CMD_STOP,
    COUNT_MAX,
    COUNT_MIN,
    HTTP_PORT,
    RDT_PORT,
    Calibration,
    RdtError,
    Record,
    decode_request,
    encode_record,
    format_netftapi2,
)

MAX_RATE = 7000.0  # Hz: the box's fastest RDT output
MAX_CATCH_UP = 0.1  # s: a tick later than this restarts the schedule instead of a burst
MAX_DELAY = 10.0  # s: the longest `delay` fault


@dataclass(frozen=True)
class NetFtFaults:
    """What the box does wrong; the default: nothing."""

    loss: float = 0.0  # fraction of records dropped, [0, 1]
    delay: float = 0.0  # s every record is held back, [0, MAX_DELAY]
    reorder: float = 0.0  # fraction of records sent after the next one, [0, 1]
    silent: bool = False  # send no record (requests are still served)
    ignore_start: bool = False  # ignore start requests
    status: int = 0  # the status word of every record (0: healthy)

    def __post_init__(self) -> None:
        for name in ("loss", "reorder"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
                raise ValueError(f"fault {name} must be a fraction in [0, 1], got {v!r}")
        d = self.delay
        if isinstance(d, bool) or not isinstance(d, int | float) or not 0.0 <= d <= MAX_DELAY:
            raise ValueError(f"fault delay must be in [0, {MAX_DELAY:g}] s, got {d!r}")
        for name in ("silent", "ignore_start"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"fault {name} must be a bool, got {getattr(self, name)!r}")
        s = self.status
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= 0xFFFFFFFF:
            raise ValueError(f"fault status must be a uint32, got {s!r}")


def _wrench(force: Sequence[float], torque: Sequence[float]) -> tuple[tuple, tuple]:
    f, t = tuple(float(v) for v in force), tuple(float(v) for v in torque)
    if len(f) != 3 or len(t) != 3:
        raise ValueError(f"force and torque need 3 values each, got {len(f)} and {len(t)}")
    if not all(math.isfinite(v) for v in f + t):
        raise ValueError(f"wrench must be finite, got force {f}, torque {t}")
    return f, t


class NetFtBox:
    """The emulated box. Ports 0 pick free ones (see `rdt_port`, `http_port`)."""

    def __init__(self, address: str = "127.0.0.1", rdt_port: int = RDT_PORT,
                 http_port: int = HTTP_PORT, counts_per_force: float = 1_000_000,
                 counts_per_torque: float = 1_000_000, force_unit: str = "N",
                 torque_unit: str = "Nm", rate: float = 500.0, seed: int = 0,
                 faults: NetFtFaults | None = None, http: bool = True) -> None:
        if not (isinstance(rate, int | float) and 0 < rate <= MAX_RATE):
            raise ValueError(f"rate must be in (0, {MAX_RATE:g}] Hz, got {rate!r}")
        self.calibration = Calibration(float(counts_per_force), float(counts_per_torque),
                                       force_unit, torque_unit, float(rate))
        self.rate = float(rate)
        self._xml = format_netftapi2(self.calibration, {
            "prodname": "Net F/T (emulated)", "setcfgsel": "0", "comrdte": "1"}).encode()
        self._faults = faults or NetFtFaults()
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._client: tuple[str, int] | None = None
        self._streaming = False
        self._remaining: int | None = None
        self._origin = 0.0  # s: the schedule's start; record k is due at origin + k / rate
        self._k = 0
        self._rdt_seq = 0
        self._ft_seq = 0
        self._held: bytes | None = None
        self._delayed: deque[tuple[float, bytes]] = deque()
        self.counters = dict.fromkeys(
            ("sent", "dropped", "silenced", "reordered", "send_errors", "starts", "stops",
             "ignored_starts", "bad_requests", "unsupported_requests", "late_ticks",
             "saturated", "http_requests"), 0)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._http: ThreadingHTTPServer | None = None
        try:
            self._sock.bind((address, rdt_port))
            self._sock.setblocking(False)
            if http:
                self._http = ThreadingHTTPServer((address, http_port), self._handler())
                self._http.daemon_threads = True
                threading.Thread(target=self._http.serve_forever, name="netft_box_http",
                                 daemon=True).start()
        except OSError:
            self._sock.close()
            raise
        self.address = address

    # -- configuration ---------------------------------------------------------------------
    @property
    def rdt_port(self) -> int:
        return self._sock.getsockname()[1]

    @property
    def http_port(self) -> int | None:
        return None if self._http is None else self._http.server_address[1]

    @property
    def faults(self) -> NetFtFaults:
        return self._faults

    @faults.setter
    def faults(self, faults: NetFtFaults) -> None:
        if not isinstance(faults, NetFtFaults):
            raise ValueError(f"faults must be a NetFtFaults, got {type(faults).__name__}")
        self._faults = faults

    def set_faults(self, **kw: Any) -> NetFtFaults:
        """Change the named faults, keep the others; ValueError (nothing changed) for an
        unknown name or a bad value."""
        names = {f.name for f in dataclasses.fields(NetFtFaults)}
        unknown = sorted(set(kw) - names)
        if unknown:
            raise ValueError(f"unknown fault(s) {unknown}; known: {sorted(names)}")
        self._faults = dataclasses.replace(self._faults, **kw)
        return self._faults

    # -- the loop --------------------------------------------------------------------------
    def tick(self, now: float, force: Sequence[float], torque: Sequence[float]) -> None:
        """Serve the pending requests, then send the records due up to `now` (s, the owner's
        monotonic clock) carrying this wrench (N, N m). A non-finite or misshapen wrench
        raises ValueError before anything happens."""
        f, t = _wrench(force, torque)
        with self._lock:
            self._serve_requests(now)
            if self._streaming:
                counts = self._counts(f, t)
                if now - self._due() > MAX_CATCH_UP:
                    self.counters["late_ticks"] += 1
                    self._origin, self._k = now, 0
                while self._streaming and self._due() <= now:
                    self._emit(counts, self._due())
                    self._k += 1
            self._release(now)

    def _due(self) -> float:
        return self._origin + self._k / self.rate

    def _counts(self, force: tuple, torque: tuple) -> tuple[int, ...]:
        raw = self.calibration.to_counts(force, torque)
        counts = tuple(min(max(c, COUNT_MIN), COUNT_MAX) for c in raw)
        if counts != raw:
            self.counters["saturated"] += 1
        return counts

    def _serve_requests(self, now: float) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(64)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # an ICMP error from an earlier send: nothing to read
                continue
            try:
                req = decode_request(data)
            except RdtError:
                self.counters["bad_requests"] += 1
                continue
            if req.command == CMD_START_REALTIME:
                if self._faults.ignore_start:
                    self.counters["ignored_starts"] += 1
                    continue
                self.counters["starts"] += 1
                self._flush_held()
                self._client = addr
                self._streaming = True
                self._remaining = req.sample_count or None
                self._rdt_seq = 0
                self._origin, self._k = now, 0
            elif req.command == CMD_STOP:
                self.counters["stops"] += 1
                self._flush_held()
                self._streaming = False
            else:
                self.counters["unsupported_requests"] += 1

    def _emit(self, counts: tuple[int, ...], due: float) -> None:
        self._rdt_seq = (self._rdt_seq + 1) & 0xFFFFFFFF
        self._ft_seq = (self._ft_seq + 1) & 0xFFFFFFFF
        faults = self._faults
        data = encode_record(Record(self._rdt_seq, self._ft_seq, faults.status, counts))
        if self._remaining is not None:
            self._remaining -= 1
            if self._remaining <= 0:
                self._streaming = False
        if faults.silent:
            self.counters["silenced"] += 1
            return
        if faults.loss and self._rng.random() < faults.loss:
            self.counters["dropped"] += 1
            return
        if self._held is not None:
            held, self._held = self._held, None
            self._queue(data, due)
            self._queue(held, due)
            self.counters["reordered"] += 1
        elif faults.reorder and self._rng.random() < faults.reorder:
            self._held = data
        else:
            self._queue(data, due)

    def _flush_held(self) -> None:
        if self._held is not None:
            held, self._held = self._held, None
            self._send(held)

    def _queue(self, data: bytes, due: float) -> None:
        if self._faults.delay > 0:
            self._delayed.append((due + self._faults.delay, data))
        else:
            self._send(data)

    def _release(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            self._send(self._delayed.popleft()[1])

    def _send(self, data: bytes) -> None:
        if self._client is None:
            return
        try:
            self._sock.sendto(data, self._client)
            self.counters["sent"] += 1
        except OSError:  # full buffer, or the client's port closed: a record lost on the wire
            self.counters["send_errors"] += 1

    def send_raw(self, data: bytes) -> bool:
        """Send `data` as it is to the streaming client (a malformed datagram for tests);
        False when no client has asked for a stream yet."""
        with self._lock:
            if self._client is None:
                return False
            self._send(data)
            return True

    # -- HTTP ------------------------------------------------------------------------------
    def _handler(self) -> type[BaseHTTPRequestHandler]:
        box = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # http.server calls it by this name
                box.counters["http_requests"] += 1
                if self.path.split("?", 1)[0] != "/netftapi2.xml":
                    self.send_error(404, "not found")
                    return
                self.send_response(200)
                self.send_header("Content-Type", "text/xml")
                self.send_header("Content-Length", str(len(box._xml)))
                self.end_headers()
                self.wfile.write(box._xml)

            def log_message(self, *_args: Any) -> None:  # quiet: the owner logs
                pass

        return Handler

    # -- state -----------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """Where the box stands: streaming, to whom, the sequence numbers, every counter and
        the faults in force."""
        with self._lock:
            return {
                "streaming": self._streaming, "client": self._client,
                "rdt_sequence": self._rdt_seq, "ft_sequence": self._ft_seq,
                "delayed": len(self._delayed), "rate": self.rate,
                "rdt_port": self.rdt_port, "http_port": self.http_port,
                "faults": dataclasses.asdict(self._faults), **self.counters,
            }

    def close(self) -> None:
        """Stop serving HTTP and close the RDT socket; a second call does nothing."""
        if self._http is not None:
            self._http.shutdown()
            self._http.server_close()
            self._http = None
        self._sock.close()

    def __enter__(self) -> NetFtBox:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
