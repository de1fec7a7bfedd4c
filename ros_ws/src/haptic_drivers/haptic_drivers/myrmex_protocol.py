"""The Myrmex V2 serial protocol (agni serial protocol, version 1), without ROS, I/O or clocks.

Learned from the public `ubi-agni/agni_serial_protocol` (serial_protocol.cpp and its defines);
everything is little-endian. Every datagram starts with the header F0 C4 and ends with an XOR
checksum of all bytes before it (header included):

    data frame    F0 C4 | id (1) | timestamp (4, uint32) | 256 x uint16 | checksum      520 bytes
    config reply  F0 C4 00 | version | device type | n | n x (sensor type u16, length u16) | chk
    error         F0 C4 FE | code | chk   (code 0x00, 0xF0..0xF2; a code 0x01..0xEE is the
                  length of a text that follows before the checksum)
    command       F0 C4 | destination | command | [count u16 | data] | checksum

Each payload value is 4 MSB ADC channel + 12 LSB value; the decoder keeps the 12 bits. The
256 values reach the row-major 16 x 16 image through a look-up table, `lut[k]` = the row-major
index of wire value k. The public driver's table (`myrmex_data_lut`) is not in the public
sources this was written from, so the default is the identity; a real pad's table goes in a
file (`load_lut`). Assumptions where the sources are silent (each a parameter):

- DATA_ID 0x01: the datagram id of the module's one sensor (logical sensor ids start at 1).
- the timestamp's unit (device ticks; passed through, never interpreted).
- the period command: destination = sensor id, count 2, period uint16 in units of 100 us (as
  the public driver's `set_period`); the frame rate of a pad left alone is unknown.

The decoder resynchronises on F0 C4: bytes before a header, a datagram whose checksum fails
and a header with an unknown id are skipped one byte at a time and counted, so a driver that
opens a port mid-frame, or a stream with garbage in it, finds the next whole frame.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HEADER = b"\xf0\xc4"
ROWS = COLS = 16
TAXELS = ROWS * COLS
TIMESTAMP_LEN = 4
PAYLOAD_LEN = 2 * TAXELS
FRAME_LEN = len(HEADER) + 1 + TIMESTAMP_LEN + PAYLOAD_LEN + 1  # 520
VALUE_MASK = 0x0FFF  # 12-bit value; the 4 MSB are the ADC channel
FULL_SCALE = 4095

DID_MASTER = 0x00  # config reply (and commands to the whole device)
DID_ERROR = 0xFE
DID_MAX_SENSOR = 0xC9  # logical sensor ids are 0x01..0xC9
DATA_ID = 0x01  # assumption: the module's one sensor

CMD_STOP = 0x00
CMD_CONFIG = 0xC0
CMD_TOPOLOGY = 0xC1
CMD_SERIAL = 0xC2
CMD_PERIOD = 0xD0
CMD_ALIVE = 0xF0
CMD_START = 0xF1  # start continuous streaming, all sensors
COMMANDS_WITH_DATA = frozenset({CMD_PERIOD})

ERR_UNKNOWN = 0x00
ERR_CHECKSUM = 0xF0
ERR_UNKNOWN_COMMAND = 0xF1
ERR_UNKNOWN_SENSOR = 0xF2
ERR_TEXT_MAX = 0xEF  # codes 0x01..0xEE: length of a text

PERIOD_UNIT_US = 100
PROTOCOL_VERSION = 1
MAX_CONFIG_SENSORS = 16  # a larger count in a config reply is taken for a false header


def checksum(data: bytes | bytearray | memoryview) -> int:
    """XOR of all bytes (the protocol's checksum)."""
    arr = np.frombuffer(data, dtype=np.uint8)
    return int(np.bitwise_xor.reduce(arr)) if arr.size else 0


def _with_checksum(body: bytes) -> bytes:
    return body + bytes([checksum(body)])


# ---------------------------------------------------------------------------- look-up tables
def identity_lut() -> np.ndarray:
    return np.arange(TAXELS, dtype=np.intp)


def check_lut(lut: Iterable[int]) -> np.ndarray:
    """`lut` as an index array; ValueError unless it is a permutation of 0..255."""
    arr = np.asarray(list(lut) if not isinstance(lut, np.ndarray) else lut)
    if arr.shape != (TAXELS,) or arr.dtype.kind not in "iu":
        raise ValueError(f"a LUT must be {TAXELS} integers, got shape {arr.shape} "
                         f"dtype {arr.dtype}")
    if not np.array_equal(np.sort(arr), np.arange(TAXELS)):
        raise ValueError(f"a LUT must be a permutation of 0..{TAXELS - 1}")
    return arr.astype(np.intp)


def load_lut(spec: str) -> np.ndarray:
    """'identity', or the path of a text file of 256 integers (whitespace or commas; '#'
    comments): wire value k goes to row-major index lut[k]. ValueError on anything else."""
    if spec == "identity":
        return identity_lut()
    path = Path(spec)
    if not path.is_file():
        raise ValueError(f"lut must be 'identity' or a file of {TAXELS} indices; "
                         f"no file {spec!r}")
    words = []
    for line in path.read_text().splitlines():
        words += line.split("#", 1)[0].replace(",", " ").split()
    try:
        values = [int(w, 0) for w in words]
    except ValueError as exc:
        raise ValueError(f"lut file {spec}: {exc}") from None
    try:
        return check_lut(np.array(values, dtype=np.int64))
    except ValueError as exc:
        raise ValueError(f"lut file {spec}: {exc}") from None


# ---------------------------------------------------------------------------- encoders
def encode_frame(device_id: int, timestamp: int, values256: Iterable[int] | np.ndarray,
                 channels: Iterable[int] | np.ndarray | None = None) -> bytes:
    """One data frame. `values256`: the 256 12-bit values in wire order; `channels`: the 4-bit
    channel of each (default 0). ValueError on a value or channel out of range."""
    if not 0 <= device_id <= 0xFF:
        raise ValueError(f"device_id must be a byte, got {device_id}")
    values = np.asarray(values256)
    if values.shape != (TAXELS,) or values.dtype.kind not in "iu":
        raise ValueError(f"a frame has {TAXELS} integer values, got shape {values.shape} "
                         f"dtype {values.dtype}")
    if values.min() < 0 or values.max() > VALUE_MASK:
        raise ValueError(f"values must be 12-bit (0..{VALUE_MASK})")
    ch = np.zeros(TAXELS, dtype=np.int64) if channels is None else np.asarray(channels)
    if ch.shape != (TAXELS,) or ch.min() < 0 or ch.max() > 0xF:
        raise ValueError("channels must be 256 values in 0..15")
    words = (ch.astype(np.uint16) << 12) | values.astype(np.uint16)
    body = (HEADER + bytes([device_id]) + struct.pack("<I", timestamp & 0xFFFFFFFF)
            + words.astype("<u2").tobytes())
    return _with_checksum(body)


def encode_command(destination: int, command: int, count: int = 0, data: bytes = b"") -> bytes:
    """A command datagram; with `data`, preceded by `count` (items, uint16) as the public
    driver's gen_command does."""
    body = HEADER + bytes([destination, command])
    if data:
        body += struct.pack("<H", count) + data
    return _with_checksum(body)


def stop_command() -> bytes:
    """F0 C4 00 00 34: stop streaming."""
    return encode_command(DID_MASTER, CMD_STOP)


def start_command() -> bytes:
    """F0 C4 00 F1 C5: start continuous streaming of all sensors."""
    return encode_command(DID_MASTER, CMD_START)


def config_request() -> bytes:
    """F0 C4 00 C0 F4: ask for the config reply."""
    return encode_command(DID_MASTER, CMD_CONFIG)


def period_units(period_us: int) -> int:
    """`period_us` in the device's 100 us units; ValueError unless a multiple of 100 in
    [100, 6553500]."""
    if isinstance(period_us, bool) or int(period_us) != period_us:
        raise ValueError(f"period_us must be an integer, got {period_us!r}")
    period_us = int(period_us)
    if period_us % PERIOD_UNIT_US or not 1 <= period_us // PERIOD_UNIT_US <= 0xFFFF:
        raise ValueError(f"period_us must be a multiple of {PERIOD_UNIT_US} in "
                         f"[{PERIOD_UNIT_US}, {0xFFFF * PERIOD_UNIT_US}], got {period_us}")
    return period_us // PERIOD_UNIT_US


def period_command(sensor_id: int, period_us: int) -> bytes:
    """F0 C4 id D0 02 00 lo hi chk: one sensor's sampling period."""
    if not 1 <= sensor_id <= DID_MAX_SENSOR:
        raise ValueError(f"sensor_id must be in 1..{DID_MAX_SENSOR}, got {sensor_id}")
    return encode_command(sensor_id, CMD_PERIOD, 2, struct.pack("<H", period_units(period_us)))


def encode_config_reply(device_type: int, sensors: Iterable[tuple[int, int]]) -> bytes:
    """The config reply (for the emulator): (sensor type, data length) per sensor."""
    sensors = list(sensors)
    body = HEADER + bytes([DID_MASTER, PROTOCOL_VERSION, device_type, len(sensors)])
    for sensor_type, length in sensors:
        body += struct.pack("<HH", sensor_type, length)
    return _with_checksum(body)


def encode_error(code: int, text: bytes = b"") -> bytes:
    """An error datagram (for the emulator)."""
    if text:
        return _with_checksum(HEADER + bytes([DID_ERROR, len(text)]) + text)
    return _with_checksum(HEADER + bytes([DID_ERROR, code]))


# ---------------------------------------------------------------------------- decoded items
@dataclass(frozen=True)
class Frame:
    """One decoded frame: `values` (16, 16) uint16 12-bit counts, row-major after the LUT."""

    device_id: int
    timestamp: int
    values: np.ndarray


@dataclass(frozen=True)
class ConfigReply:
    version: int
    device_type: int
    sensors: tuple[tuple[int, int], ...]  # (sensor type, data length in bytes)


@dataclass(frozen=True)
class DeviceError:
    code: int
    text: str = ""


@dataclass(frozen=True)
class Command:
    """A command as the device receives it."""

    destination: int
    command: int
    count: int = 0
    data: bytes = b""


class FrameDecoder:
    """Bytes in any chunking -> whole, checksum-verified frames; counts what it drops.

    Counters: `frames`, `checksum_errors` (datagrams whose checksum failed, frames or
    replies), `garbage_bytes` (every byte not part of a valid datagram: before a header,
    those of a failed datagram, unknown ids), `unknown_ids` (headers with an id that is not
    the data id, the config reply's or the error's). Config replies and device errors are
    queued for `take_replies()`.
    """

    def __init__(self, device_id: int = DATA_ID, lut: Iterable[int] | np.ndarray | None = None,
                 max_replies: int = 32) -> None:
        if not 1 <= device_id <= DID_MAX_SENSOR:
            raise ValueError(f"device_id must be in 1..{DID_MAX_SENSOR}, got {device_id}")
        self.device_id = device_id
        self.lut = identity_lut() if lut is None else check_lut(lut)
        self._buf = bytearray()
        self._replies: list[ConfigReply | DeviceError] = []
        self._max_replies = max_replies
        self.frames = 0
        self.checksum_errors = 0
        self.garbage_bytes = 0
        self.unknown_ids = 0
        self.replies_dropped = 0

    def stats(self) -> dict[str, int]:
        return {"frames": self.frames, "checksum_errors": self.checksum_errors,
                "garbage_bytes": self.garbage_bytes, "unknown_ids": self.unknown_ids}

    def reset(self) -> None:
        """Forget buffered bytes (a reopened port starts a new stream); counters stay."""
        self.garbage_bytes += len(self._buf)
        self._buf.clear()

    def take_replies(self) -> list[ConfigReply | DeviceError]:
        out, self._replies = self._replies, []
        return out

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        """The frames completed by `data` (possibly none); partial ones wait for more bytes."""
        buf = self._buf
        buf += data
        frames: list[Frame] = []
        while True:
            start = buf.find(HEADER)
            if start < 0:
                keep = 1 if buf[-1:] == HEADER[:1] else 0  # a header split across chunks
                self.garbage_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return frames
            if start:
                self.garbage_bytes += start
                del buf[:start]
            length = self._datagram_length(buf)
            if length is None:  # not enough bytes to tell
                return frames
            if length == 0:  # not a datagram: skip this header's first byte
                self.unknown_ids += 1
                self._skip(1)
                continue
            if len(buf) < length:
                return frames
            datagram = bytes(buf[:length])
            if checksum(datagram[:-1]) != datagram[-1]:
                self.checksum_errors += 1
                self._skip(1)
                continue
            del buf[:length]
            did = datagram[2]
            if did == self.device_id:
                frames.append(self._frame(datagram))
            else:
                self._reply(self._parse_reply(datagram))

    # -- internals ---------------------------------------------------------------------------
    def _skip(self, n: int) -> None:
        self.garbage_bytes += n
        del self._buf[:n]

    def _datagram_length(self, buf: bytearray) -> int | None:
        """The length of the datagram at buf[0] (a header), None if more bytes are needed to
        know, 0 if the id is not one this decoder reads."""
        if len(buf) < 4:
            return None
        did = buf[2]
        if did == self.device_id:
            return FRAME_LEN
        if did == DID_MASTER:
            if len(buf) < 6:
                return None
            if buf[3] != PROTOCOL_VERSION or buf[5] > MAX_CONFIG_SENSORS:
                return 0
            return 6 + 4 * buf[5] + 1
        if did == DID_ERROR:
            code = buf[3]
            if code in (ERR_UNKNOWN, ERR_CHECKSUM, ERR_UNKNOWN_COMMAND, ERR_UNKNOWN_SENSOR):
                return 5
            if 0 < code < ERR_TEXT_MAX:
                return 4 + code + 1
            return 0
        return 0

    def _frame(self, datagram: bytes) -> Frame:
        (timestamp,) = struct.unpack_from("<I", datagram, 3)
        words = np.frombuffer(datagram, dtype="<u2", count=TAXELS, offset=7) & VALUE_MASK
        values = np.empty(TAXELS, dtype=np.uint16)
        values[self.lut] = words
        self.frames += 1
        return Frame(datagram[2], timestamp, values.reshape(ROWS, COLS))

    @staticmethod
    def _parse_reply(datagram: bytes) -> ConfigReply | DeviceError:
        if datagram[2] == DID_MASTER:
            n = datagram[5]
            sensors = tuple(struct.unpack_from("<HH", datagram, 6 + 4 * i) for i in range(n))
            return ConfigReply(datagram[3], datagram[4], sensors)
        code = datagram[3]
        text = datagram[4:-1].decode("ascii", errors="replace") if len(datagram) > 5 else ""
        return DeviceError(code, text)

    def _reply(self, item: ConfigReply | DeviceError) -> None:
        if len(self._replies) >= self._max_replies:
            self.replies_dropped += 1
            return
        self._replies.append(item)


class CommandDecoder:
    """The device side: bytes from the host -> commands, resynchronising on F0 C4 like the
    FrameDecoder. Counts `checksum_errors` and `garbage_bytes`."""

    MAX_DATA = 64  # bytes: more is taken for a false header

    def __init__(self) -> None:
        self._buf = bytearray()
        self.checksum_errors = 0
        self.garbage_bytes = 0

    def feed(self, data: bytes | bytearray) -> list[Command]:
        buf = self._buf
        buf += data
        out: list[Command] = []
        while True:
            start = buf.find(HEADER)
            if start < 0:
                keep = 1 if buf[-1:] == HEADER[:1] else 0
                self.garbage_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return out
            self.garbage_bytes += start
            del buf[:start]
            if len(buf) < 5:
                return out
            dest, cmd = buf[2], buf[3]
            count, data_len = 0, 0
            if cmd in COMMANDS_WITH_DATA:
                if len(buf) < 6:
                    return out
                (count,) = struct.unpack_from("<H", buf, 4)
                data_len = count * (3 if dest == DID_MASTER else 1)
                if data_len > self.MAX_DATA:
                    self.garbage_bytes += 1
                    del buf[:1]
                    continue
                length = 6 + data_len + 1
            else:
                length = 5
            if len(buf) < length:
                return out
            datagram = bytes(buf[:length])
            if checksum(datagram[:-1]) != datagram[-1]:
                self.checksum_errors += 1
                self.garbage_bytes += 1
                del buf[:1]
                continue
            del buf[:length]
            out.append(Command(dest, cmd, count, datagram[6:-1] if data_len else b""))
