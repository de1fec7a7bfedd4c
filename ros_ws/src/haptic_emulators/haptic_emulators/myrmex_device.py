"""A Myrmex V2 tactile module on a pty pair: what `myrmex_driver` opens instead of /dev/ttyACM0.

The slave end (`path`) behaves like the module's USB CDC port: pyserial opens it, the driver's
commands arrive at the master end, frames leave through it (haptic_drivers/myrmex_protocol.py
has the byte layouts). The slave is held open here and set raw, so bytes pass unchanged and
the master never sees a hang-up while no driver has it open; `close()` removes the pty, as an
unplugged module disappears.

`tick(now, image)`, called by the real-time loop with the pad's pressure image in [0, 1] (the
contract's order, image[i, j]), reads the pending commands (stop, start, period, config
request; anything else gets the device's "unknown command" error) and, while streaming, writes
the frames due: raw = round((1 - p) * 4095) (unloaded = 4095, as the module reports), channel
bits = the ADC channel (k % 16 for wire value k: an assumption, drivers mask them), in wire
order through the inverse of `lut`, so a driver with the same LUT restores the image. Writes
never block: bytes the pty cannot take wait in a small queue, and frames due while it is not
empty are dropped and counted (nobody reading).

Faults on demand (`set_faults`, checked; `MyrmexFaults`): a fraction of frames with a wrong
checksum, garbage bytes between frames (never 0xF0, so they hold no false header), a fraction
of frames dropped, or silence (streaming, but nothing written).
"""

from __future__ import annotations

import dataclasses
import math
import os
import termios
import tty
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from haptic_common.validation import check_pressure_image
from haptic_drivers import myrmex_protocol as mp

DEVICE_TYPE = 0x01  # the public registration's "prototype"; the module's own id is not public
SENSOR_TYPE = 0x1616  # placeholder: the registered uid of tactile_module_16x16_v2 is not public
MAX_PENDING = 16384  # bytes queued for a slow reader; replies beyond it are dropped
MAX_BURST = 4  # frames written in one tick after a late one; older ones are skipped


@dataclass(frozen=True)
class MyrmexFaults:
    """Faults of the emulated module; all off by default."""

    checksum_error: float = 0.0  # fraction of frames sent with a wrong checksum
    garbage_bytes: int = 0  # bytes of garbage written before each frame
    drop: float = 0.0  # fraction of frames not sent
    silent: bool = False  # streaming, but nothing written (a stalled module)

    def __post_init__(self) -> None:
        for name in ("checksum_error", "drop"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not 0.0 <= v <= 1.0:
                raise ValueError(f"myrmex fault {name} must be a fraction in [0, 1], got {v!r}")
        g = self.garbage_bytes
        if isinstance(g, bool) or not isinstance(g, int) or not 0 <= g <= 4096:
            raise ValueError(f"myrmex fault garbage_bytes must be an integer in [0, 4096], "
                             f"got {g!r}")
        if not isinstance(self.silent, bool):
            raise ValueError(f"myrmex fault silent must be true or false, got {self.silent!r}")


class MyrmexDevice:
    """The emulated module; every method returns at once (see the module docstring)."""

    def __init__(self, frame_rate: float = 125.0, device_id: int = mp.DATA_ID,
                 streaming: bool = False, seed: int = 0,
                 lut: Iterable[int] | np.ndarray | None = None) -> None:
        """`frame_rate` until a period command changes it; `streaming`: already streaming
        before anyone opens the port (frames wait in, then overflow, the pty's buffer)."""
        if isinstance(frame_rate, bool) or not isinstance(frame_rate, (int, float)) \
                or not math.isfinite(frame_rate) or not 0.0 < frame_rate <= 10_000.0:
            raise ValueError(f"frame_rate must be in (0, 10000] Hz, got {frame_rate!r}")
        if not 1 <= device_id <= mp.DID_MAX_SENSOR:
            raise ValueError(f"device_id must be in 1..{mp.DID_MAX_SENSOR}, got {device_id}")
        self.device_id = device_id
        self.period = 1.0 / float(frame_rate)
        self.lut = mp.identity_lut() if lut is None else mp.check_lut(lut)
        self.channels = np.arange(mp.TAXELS) % 16
        self.faults = MyrmexFaults()
        self.streaming = bool(streaming)
        self._rng = np.random.default_rng(seed)
        self._commands = mp.CommandDecoder()
        self._pending = bytearray()
        self._next_due: float | None = None
        self._t0: float | None = None
        self.counts = {"frames_sent": 0, "frames_dropped_fault": 0, "frames_corrupted": 0,
                       "garbage_bytes_sent": 0, "frames_dropped_overflow": 0,
                       "frames_skipped_late": 0, "bytes_dropped_overflow": 0, "commands": 0,
                       "bad_commands": 0,
                       "config_replies": 0}
        self._master, self._slave = os.openpty()
        try:
            tty.setraw(self._slave, termios.TCSANOW)
            os.set_blocking(self._master, False)
            self.path = os.ttyname(self._slave)
        except BaseException:
            self.close()
            raise
        self._closed = False

    # -- faults and state -------------------------------------------------------------------
    def set_faults(self, faults: MyrmexFaults | None = None, **changes: Any) -> MyrmexFaults:
        """Replace the faults (`faults`, or the current ones with `changes`); ValueError or
        TypeError (unknown name) changes nothing."""
        base = faults if faults is not None else self.faults
        new = dataclasses.replace(base, **changes)
        self.faults = new
        return new

    def status(self) -> dict[str, Any]:
        return {"path": self.path, "streaming": self.streaming,
                "frame_rate": round(1.0 / self.period, 3), **self.counts,
                "pending_bytes": len(self._pending),
                "command_checksum_errors": self._commands.checksum_errors,
                **{f"fault_{k}": v for k, v in dataclasses.asdict(self.faults).items()}}

    def close(self) -> None:
        """Close both ends: the port disappears (a driver reading it sees the device vanish)."""
        for fd in (getattr(self, "_master", None), getattr(self, "_slave", None)):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
        self._closed = True

    def __enter__(self) -> MyrmexDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the real-time side -----------------------------------------------------------------
    def tick(self, now: float, image: np.ndarray) -> None:
        """Handle commands, then write the frames due by `now` [s] showing `image` (16 x 16,
        finite, in [0, 1]); ValueError on a bad image (nothing written)."""
        if self._closed:
            raise ValueError("the Myrmex device is closed")
        raw = self._raw(image)
        if self._t0 is None:
            self._t0 = now
        self._read_commands(now)
        self._flush_pending()
        if not self.streaming:
            return
        if self._next_due is None:
            self._next_due = now
        sent = 0
        # due within half a period: a loop ticking at the frame rate sends one per tick
        while self._next_due <= now + 0.5 * self.period:
            if sent == MAX_BURST:
                late = int((now - self._next_due) // self.period) + 1
                self.counts["frames_skipped_late"] += late
                self._next_due += late * self.period
                break
            self._emit(self._next_due, raw)
            self._next_due += self.period
            sent += 1

    def _raw(self, image: np.ndarray) -> np.ndarray:
        img = check_pressure_image(image, mp.ROWS, mp.COLS, "Myrmex image")
        return np.rint((1.0 - img) * mp.FULL_SCALE).astype(np.int64).ravel()

    def _emit(self, t: float, raw: np.ndarray) -> None:
        f = self.faults
        if f.silent:
            return
        if f.drop and self._rng.random() < f.drop:
            self.counts["frames_dropped_fault"] += 1
            return
        if self._pending:
            self.counts["frames_dropped_overflow"] += 1
            return
        stamp = round((t - (self._t0 or 0.0)) * 1e6)  # assumption: microsecond ticks
        frame = bytearray(mp.encode_frame(self.device_id, stamp, raw[self.lut], self.channels))
        if f.checksum_error and self._rng.random() < f.checksum_error:
            frame[-1] ^= int(self._rng.integers(1, 256))
            self.counts["frames_corrupted"] += 1
        if f.garbage_bytes:
            garbage = self._rng.integers(0, 0xF0, size=f.garbage_bytes, dtype=np.uint8)
            frame[:0] = garbage.tobytes()
            self.counts["garbage_bytes_sent"] += f.garbage_bytes
        self._write(bytes(frame))
        self.counts["frames_sent"] += 1

    def _write(self, data: bytes) -> None:
        if len(self._pending) + len(data) > MAX_PENDING:
            self.counts["bytes_dropped_overflow"] += len(data)
            return
        self._pending += data
        self._flush_pending()

    def _flush_pending(self) -> None:
        while self._pending:
            try:
                n = os.write(self._master, self._pending)
            except BlockingIOError:
                n = 0
            if n <= 0:
                break
            del self._pending[:n]

    def _read_commands(self, now: float) -> None:
        data = b""
        while True:
            try:
                chunk = os.read(self._master, 4096)
            except (BlockingIOError, OSError):
                break
            if not chunk:
                break
            data += chunk
        if not data:
            return
        for cmd in self._commands.feed(data):
            self.counts["commands"] += 1
            self._handle(cmd, now)

    def _handle(self, cmd: mp.Command, now: float) -> None:
        if cmd.command == mp.CMD_STOP:
            self.streaming = False
            self._next_due = None
        elif cmd.command == mp.CMD_START:
            if not self.streaming:
                self.streaming = True
                self._next_due = now
        elif cmd.command == mp.CMD_CONFIG:
            self.counts["config_replies"] += 1
            self._write(mp.encode_config_reply(DEVICE_TYPE, [(SENSOR_TYPE, mp.PAYLOAD_LEN)]))
        elif cmd.command == mp.CMD_PERIOD and self._set_period(cmd):
            pass
        else:
            self.counts["bad_commands"] += 1
            code = mp.ERR_UNKNOWN_SENSOR if cmd.command == mp.CMD_PERIOD \
                else mp.ERR_UNKNOWN_COMMAND
            self._write(mp.encode_error(code))

    def _set_period(self, cmd: mp.Command) -> bool:
        """Period for this sensor (sensor form: id, 2 bytes) or from the master form's map."""
        units = None
        if cmd.destination == self.device_id and len(cmd.data) == 2:
            units = int.from_bytes(cmd.data, "little")
        elif cmd.destination == mp.DID_MASTER:
            for i in range(0, len(cmd.data) - 2, 3):
                if cmd.data[i] == self.device_id:
                    units = int.from_bytes(cmd.data[i + 1:i + 3], "little")
        if not units:
            return False
        self.period = units * mp.PERIOD_UNIT_US * 1e-6
        return True
