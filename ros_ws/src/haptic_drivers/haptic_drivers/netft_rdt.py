"""ATI Net F/T over RDT (UDP, big-endian): one layout for the driver and the emulated box.

Re-implemented from the public protocol (ATI's Net F/T manual; read in netft_utils and
ros2_net_ft_driver, not copied):

- request, 8 bytes (`REQUEST`, '>HHI'): header 0x1234, command, sample count (0 = infinite);
- record, 36 bytes (`RECORD`, '>3I6i'): rdt_sequence, ft_sequence, status, then Fx Fy Fz Tx Ty
  Tz in counts. Force = counts / counts-per-force in the box's force unit, likewise torque;
- the calibration: `http://BOX/netftapi2.xml` (cfgcpf, cfgcpt, units scfgfu and scfgtu, the
  RDT rate comrdtrate). `parse_netftapi2` returns it with the units turned into SI factors:
  the box may be configured in lbf, kgf, N-mm..., and the contract wants N and N m.

`RdtStream` is the receiver's accounting, plain and clock-free (arrival times are passed in):
records lost (gaps in rdt_sequence), late or duplicated ones (dropped: publishing them would
send the wrench back in time), datagrams of the wrong size (refused, never half-read), records
whose status word is not 0 (published, counted, the last word kept) and the measured rate.
"""

from __future__ import annotations

import math
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import NamedTuple

RDT_PORT = 49152
HTTP_PORT = 80
HEADER = 0x1234

CMD_STOP = 0x0000
CMD_START_REALTIME = 0x0002
CMD_START_BUFFERED = 0x0003
CMD_START_MULTI_UNIT = 0x0004
CMD_RESET_THRESHOLD_LATCH = 0x0041
CMD_SOFTWARE_BIAS = 0x0042
COMMAND_NAMES = {CMD_STOP: "stop", CMD_START_REALTIME: "start real-time",
                 CMD_START_BUFFERED: "start buffered", CMD_START_MULTI_UNIT: "start multi-unit",
                 CMD_RESET_THRESHOLD_LATCH: "reset threshold latch",
                 CMD_SOFTWARE_BIAS: "software bias"}
INFINITE = 0  # sample count: stream until stopped

REQUEST = struct.Struct(">HHI")
RECORD = struct.Struct(">3I6i")
REQUEST_SIZE = REQUEST.size  # 8
RECORD_SIZE = RECORD.size  # 36
COUNT_MIN, COUNT_MAX = -(2**31), 2**31 - 1

# A record up to this many sequence numbers behind the newest is late (dropped, counted); one
# further back starts a new stream (a box that rebooted). So does a step back to one of the
# first RESTART_SEQUENCE numbers: the box numbers the stream of every start request from 1, so
# after a start request re-sent to a box that was still streaming, the new stream's first
# records are not late ones of the old stream (a record reordered among the first few of a
# stream reads as a restart too: rare, and counted in stream_restarts).
REORDER_WINDOW = 1024
RESTART_SEQUENCE = 16

LBF_N = 4.4482216152605  # N per pound-force (exact by definition)
KGF_N = 9.80665  # N per kilogram-force (standard gravity)
INCH_M, FOOT_M = 0.0254, 0.3048
# The box's unit names (ATI's configuration pages), lower-cased with '-' and spaces removed,
# so "N-m", "Nm" and "N m" are one unit. Grams and kilograms on a force axis are gram- and
# kilogram-force.
FORCE_UNITS: dict[str, float] = {
    "n": 1.0, "kn": 1e3, "lbf": LBF_N, "klbf": 1e3 * LBF_N, "g": KGF_N * 1e-3,
    "gf": KGF_N * 1e-3, "kg": KGF_N, "kgf": KGF_N,
}
TORQUE_UNITS: dict[str, float] = {
    "nm": 1.0, "nmm": 1e-3, "knm": 1e3, "lbfin": LBF_N * INCH_M, "lbfft": LBF_N * FOOT_M,
    "klbfin": 1e3 * LBF_N * INCH_M, "klbfft": 1e3 * LBF_N * FOOT_M, "kgcm": KGF_N * 1e-2,
    "kgfcm": KGF_N * 1e-2, "kgm": KGF_N, "kgfm": KGF_N, "gcm": KGF_N * 1e-5,
    "gfcm": KGF_N * 1e-5,
}


class RdtError(ValueError):
    """A datagram, request or calibration that cannot be read as the protocol says."""


class Request(NamedTuple):
    command: int
    sample_count: int


class Record(NamedTuple):
    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]  # Fx Fy Fz Tx Ty Tz


def encode_request(command: int, sample_count: int = INFINITE) -> bytes:
    """The 8-byte request for `command` (CMD_*), `sample_count` records (0: until stopped)."""
    if not 0 <= command <= 0xFFFF or not 0 <= sample_count <= 0xFFFFFFFF:
        raise RdtError(f"request out of range: command {command}, sample count {sample_count}")
    return REQUEST.pack(HEADER, command, sample_count)


def decode_request(data: bytes) -> Request:
    """The request in `data`; RdtError for a wrong size or header."""
    if len(data) != REQUEST_SIZE:
        raise RdtError(f"request of {len(data)} bytes, expected {REQUEST_SIZE}")
    header, command, count = REQUEST.unpack(data)
    if header != HEADER:
        raise RdtError(f"request header 0x{header:04x}, expected 0x{HEADER:04x}")
    return Request(command, count)


def encode_record(record: Record) -> bytes:
    """The 36-byte datagram of `record` (counts must fit int32: the box's own range)."""
    if len(record.counts) != 6:
        raise RdtError(f"a record has 6 counts, got {len(record.counts)}")
    try:
        return RECORD.pack(record.rdt_sequence & 0xFFFFFFFF, record.ft_sequence & 0xFFFFFFFF,
                           record.status, *record.counts)
    except struct.error as exc:
        raise RdtError(f"record out of range: {exc}") from None


def decode_record(data: bytes) -> Record:
    """The record in `data`; RdtError for any size but 36."""
    if len(data) != RECORD_SIZE:
        raise RdtError(f"record of {len(data)} bytes, expected {RECORD_SIZE}")
    rdt, ft, status, *counts = RECORD.unpack(data)
    return Record(rdt, ft, status, tuple(counts))


def _unit_key(unit: str) -> str:
    return unit.strip().lower().replace("-", "").replace(" ", "").replace("·", "")


def force_unit_to_n(unit: str) -> float:
    """N per `unit` (the box's scfgfu); RdtError naming the unit if unknown."""
    try:
        return FORCE_UNITS[_unit_key(unit)]
    except KeyError:
        raise RdtError(f"unknown force unit {unit!r} (known: lbf, klbf, N, kN, g, kg)") from None


def torque_unit_to_nm(unit: str) -> float:
    """N m per `unit` (the box's scfgtu); RdtError naming the unit if unknown."""
    try:
        return TORQUE_UNITS[_unit_key(unit)]
    except KeyError:
        raise RdtError(f"unknown torque unit {unit!r} (known: lbf-in, lbf-ft, klbf-in, N-m, "
                       f"N-mm, kN-m, kgf-cm, g-cm)") from None


@dataclass(frozen=True)
class Calibration:
    """Counts per force and torque unit, those units, and the box's RDT rate (None: unknown)."""

    counts_per_force: float
    counts_per_torque: float
    force_unit: str = "N"
    torque_unit: str = "N-m"
    rdt_rate: float | None = None

    def __post_init__(self) -> None:
        for name in ("counts_per_force", "counts_per_torque"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise RdtError(f"{name} must be a finite number > 0, got {v!r}")
        if self.rdt_rate is not None and not (math.isfinite(self.rdt_rate)
                                              and self.rdt_rate > 0):
            raise RdtError(f"rdt_rate must be > 0 or None, got {self.rdt_rate!r}")
        force_unit_to_n(self.force_unit)
        torque_unit_to_nm(self.torque_unit)

    @property
    def force_scale(self) -> float:
        """N per count."""
        return force_unit_to_n(self.force_unit) / self.counts_per_force

    @property
    def torque_scale(self) -> float:
        """N m per count."""
        return torque_unit_to_nm(self.torque_unit) / self.counts_per_torque

    def to_wrench(self, counts: tuple[int, ...]
                  ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(force [N], torque [N m]) of a record's six counts."""
        fs, ts = self.force_scale, self.torque_scale
        return ((counts[0] * fs, counts[1] * fs, counts[2] * fs),
                (counts[3] * ts, counts[4] * ts, counts[5] * ts))

    def to_counts(self, force: tuple[float, ...], torque: tuple[float, ...]
                  ) -> tuple[int, int, int, int, int, int]:
        """The six counts (rounded, not clamped) of a wrench in N and N m."""
        fs, ts = self.force_scale, self.torque_scale
        return tuple(round(f / fs) for f in force) + tuple(round(t / ts) for t in torque)


def _field(root: ET.Element, tag: str) -> str | None:
    el = root.find(f".//{tag}") if root.tag != tag else root
    if el is None or el.text is None or not el.text.strip():
        return None
    return el.text.strip()


def _positive(text: str, tag: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise RdtError(f"netftapi2.xml: <{tag}> must be a number > 0, got {text!r}")
    return value


def parse_netftapi2(xml_text: str) -> Calibration:
    """The calibration in the box's netftapi2.xml: cfgcpf, cfgcpt, scfgfu, scfgtu (all
    required: a missing unit is refused, not assumed), comrdtrate (optional). RdtError names
    the field that is missing or wrong."""
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise RdtError(f"netftapi2.xml is not XML: {exc}") from None
    values = {}
    for tag, what in (("cfgcpf", "counts per force"), ("cfgcpt", "counts per torque"),
                      ("scfgfu", "force unit"), ("scfgtu", "torque unit")):
        text = _field(root, tag)
        if text is None:
            raise RdtError(f"netftapi2.xml has no <{tag}> ({what})")
        values[tag] = text
    rate_text = _field(root, "comrdtrate")
    return Calibration(
        counts_per_force=_positive(values["cfgcpf"], "cfgcpf"),
        counts_per_torque=_positive(values["cfgcpt"], "cfgcpt"),
        force_unit=values["scfgfu"], torque_unit=values["scfgtu"],
        rdt_rate=None if rate_text is None else _positive(rate_text, "comrdtrate"))


def format_netftapi2(cal: Calibration, extra: dict[str, str] | None = None) -> str:
    """A netftapi2.xml document carrying `cal` (what the emulated box serves)."""
    def num(v: float) -> str:
        return str(int(v)) if float(v).is_integer() else repr(float(v))

    fields = {"cfgcpf": num(cal.counts_per_force), "cfgcpt": num(cal.counts_per_torque),
              "scfgfu": cal.force_unit, "scfgtu": cal.torque_unit, **(extra or {})}
    if cal.rdt_rate is not None:
        fields["comrdtrate"] = num(cal.rdt_rate)
    root = ET.Element("netft")
    for tag, text in fields.items():
        ET.SubElement(root, tag).text = text
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode")


def seq_diff(new: int, old: int) -> int:
    """`new - old` on the uint32 sequence circle, in [-2**31, 2**31)."""
    return ((new - old + 2**31) % 2**32) - 2**31


@dataclass(frozen=True)
class StreamStats:
    received: int  # records accepted (published)
    lost: int  # sequence numbers never seen (a late arrival takes its number back out)
    out_of_order: int  # records that came late or twice: dropped
    bad_size: int  # datagrams that were not 36 bytes: refused
    status_errors: int  # accepted records whose status word was not 0
    last_status: int  # the last non-zero status word (0: none yet)
    stream_restarts: int  # new streams (a start request answered, or a box restart)
    rate_hz: float  # records accepted per second since the previous stats() call


class RdtStream:
    """Accounting of one RDT stream: which datagrams to publish and what went wrong."""

    def __init__(self, window: int = REORDER_WINDOW) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.window = window
        self.received = self.lost = self.out_of_order = self.bad_size = 0
        self.status_errors = self.last_status = self.stream_restarts = 0
        self.last_sequence: int | None = None
        self.last_time: float | None = None
        self.first_time: float | None = None
        self._missing: set[int] = set()
        self._rate_mark: tuple[float, int] | None = None

    def accept(self, data: bytes, now: float) -> Record | None:
        """The record in `data` if it is to be published (the newest so far), else None: a
        wrong size, a late or a duplicate record, each counted."""
        try:
            rec = decode_record(data)
        except RdtError:
            self.bad_size += 1
            return None
        last = self.last_sequence
        if last is None:
            self._missing.clear()
        else:
            d = seq_diff(rec.rdt_sequence, last)
            if d <= 0 and (d <= -self.window or rec.rdt_sequence <= RESTART_SEQUENCE):
                self.stream_restarts += 1
                self._missing.clear()
            elif d <= 0:
                self.out_of_order += 1
                if rec.rdt_sequence in self._missing:
                    self._missing.discard(rec.rdt_sequence)
                    self.lost -= 1
                return None
            else:
                self._gap(last, d)
        self.last_sequence = rec.rdt_sequence
        self.last_time = now
        if self.first_time is None:
            self.first_time = now
        self.received += 1
        if rec.status != 0:
            self.status_errors += 1
            self.last_status = rec.status
        return rec

    def _gap(self, last: int, d: int) -> None:
        self.lost += d - 1
        if d - 1 <= self.window:
            self._missing.update((last + k) & 0xFFFFFFFF for k in range(1, d))
        if len(self._missing) > self.window:  # forget the oldest: too late to be reordered
            newest = (last + d) & 0xFFFFFFFF
            self._missing = {s for s in self._missing
                             if -self.window < seq_diff(s, newest) < 0}

    def age(self, now: float) -> float | None:
        """Seconds since the last accepted record (None: none yet)."""
        return None if self.last_time is None else now - self.last_time

    def stats(self, now: float) -> StreamStats:
        """The counters, and the rate of accepted records since the previous call (the first
        call: since the first record)."""
        if self._rate_mark is None:
            self._rate_mark = (now if self.first_time is None else self.first_time, 0)
        t0, n0 = self._rate_mark
        dt = now - t0
        rate = (self.received - n0) / dt if dt > 0 else 0.0
        self._rate_mark = (now, self.received)
        return StreamStats(self.received, self.lost, self.out_of_order, self.bad_size,
                           self.status_errors, self.last_status, self.stream_restarts, rate)


class StartWatchdog:
    """When to send the start request, and whether the stream is stale; clock-free.

    A start request is a UDP datagram and may be lost (or the box may still be booting), so
    while no record flows it is sent again: every `start_period` for the first `start_retries`
    tries of an outage, then every `slow_period` for as long as it lasts (a box that comes
    back later is picked up without a restart; `given_up` tells the owner to say so loudly).
    Records flow while the newest is at most `timeout` old; an older one makes the stream
    stale, which starts a new outage (counted in `restarts`).
    """

    def __init__(self, timeout: float, start_period: float, start_retries: int,
                 slow_period: float = 1.0) -> None:
        for name, v in (("timeout", timeout), ("start_period", start_period),
                        ("slow_period", slow_period)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0 s, got {v!r}")
        if start_retries < 1:
            raise ValueError(f"start_retries must be >= 1, got {start_retries}")
        self.timeout, self.start_period = timeout, start_period
        self.start_retries, self.slow_period = start_retries, slow_period
        self.starts = 0  # start requests sent
        self.restarts = 0  # outages after records had flowed
        self.tries = 0  # start requests sent in the current outage
        self.outage = True  # no record flowing (the start-up counts as one, not as a restart)
        self._last_sent: float | None = None

    def flowing(self, now: float, last_record: float | None) -> bool:
        return last_record is not None and now - last_record <= self.timeout

    def stale(self, now: float, last_record: float | None) -> bool:
        """Records had come, but none for longer than `timeout`."""
        return last_record is not None and not self.flowing(now, last_record)

    def given_up(self, now: float) -> bool:
        """The quick tries of this outage are spent, the last one unanswered for a period."""
        return (self.outage and self.tries >= self.start_retries
                and self._last_sent is not None and now - self._last_sent >= self.start_period)

    def poll(self, now: float, last_record: float | None) -> bool:
        """True when a start request is to be sent now (counted as sent)."""
        if self.flowing(now, last_record):
            self.outage, self.tries = False, 0
            return False
        if not self.outage:
            self.outage, self.tries = True, 0
            self.restarts += 1
            self._last_sent = None
        period = self.start_period if self.tries < self.start_retries else self.slow_period
        if self._last_sent is not None and now - self._last_sent < period:
            return False
        self._last_sent = now
        self.tries += 1
        self.starts += 1
        return True
