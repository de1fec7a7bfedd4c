"""`myrmex_driver`: the Myrmex V2 tactile module over USB CDC serial -> `myrmex/raw`.

Publishes `myrmex/raw` (sensor_msgs/Image, `mono16`, 16 x 16, the 12-bit counts row-major
after the LUT, channel bits masked; sensor-data QoS; stamped with the node's clock when the
frame arrives; frame `frame_id`), which `myrmex_adapter` turns into the contract's
`tactile/image` (the counts are the module's own: unloaded = 4095). And `diagnostics`
(diagnostic_msgs/DiagnosticArray, 1 Hz): frames, checksum_errors, garbage_bytes, rate_hz,
reconnects, restarts; ERROR while the port is not open, WARN with no frame for `timeout` s or
with checksum errors in the last second.

On opening the port: stop, flush the input (a module may already be streaming), config
request (the reply is logged), period (unless `period_us` is 0), start. No frame for `timeout`
s: the stop/period/start sequence again (counted as a restart). A port that fails (unplugged,
the pty closed) is closed with the error logged and opened again every `retry_period` s; a
udev symlink (`/dev/myrmex02`) as `device` follows the module to whatever ttyACM it gets.
Shutdown sends stop. Frames are decoded in myrmex_protocol.py (plain Python).
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
import serial
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from haptic_common.spinning import log_at, run_node
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from . import myrmex_protocol as mp

RAW_ENCODING = "mono16"
READ_TIMEOUT_S = 0.05  # a read returns at least this often (shutdown, timeouts)
WRITE_TIMEOUT_S = 0.5
DIAGNOSTICS_PERIOD_S = 1.0
FAILED: list[BaseException] = []  # set by a reader thread that raised: main exits 1

DEFAULTS: dict[str, Any] = {
    "device": "/dev/ttyACM0",  # the module's CDC port, or a udev symlink to it
    "baudrate": 115200,  # USB CDC ignores it; termios wants one
    "device_id": mp.DATA_ID,  # datagram id of the module's sensor (assumption: 1)
    "period_us": 8000,  # frame period sent at start (125 Hz, the stack's tactile_rate);
    #                     multiple of 100; 0 = leave the module's own period
    "frame_id": "myrmex_sensor",
    "timeout": 0.5,  # s without a frame: WARN, and the start sequence again
    "retry_period": 1.0,  # s between attempts to open a failed port
    "lut": "identity",  # 'identity' or a file of 256 row-major indices (myrmex_protocol)
}


class MyrmexLink:
    """The serial side, ROS-free: open (and reopen) the port, start streaming, read and
    decode in a thread, hand each frame with its arrival time to `on_frame`."""

    def __init__(self, device: str, baudrate: int, device_id: int, period_us: int,
                 lut: np.ndarray, timeout: float, retry_period: float,
                 on_frame: Callable[[mp.Frame], None], log: Callable[[str, str], None],
                 on_fatal: Callable[[BaseException], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.device, self.baudrate, self.device_id = device, baudrate, device_id
        self.period_us, self.timeout, self.retry_period = period_us, timeout, retry_period
        self._on_frame, self._log, self._clock = on_frame, log, clock
        self._on_fatal = on_fatal
        self.decoder = mp.FrameDecoder(device_id, lut)
        self._ser: serial.Serial | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="myrmex_reader", daemon=True)
        self.connected = False
        self.opens = 0
        self.restarts = 0
        self._quiet_restarts = 0
        self.open_failures = 0
        self.last_error = ""
        self.last_frame_at: float | None = None
        self._quiet_since = clock()

    # -- control ------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        """Stop the reader; the port gets a stop command and is closed."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {**self.decoder.stats(), "connected": self.connected,
                    "reconnects": max(0, self.opens - 1), "restarts": self.restarts,
                    "open_failures": self.open_failures, "last_error": self.last_error,
                    "last_frame_at": self.last_frame_at}

    # -- the reader thread --------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self._ser is None and not self._open():
                    self._stop.wait(self.retry_period)
                    continue
                try:
                    self._read_once()
                except (serial.SerialException, OSError) as exc:
                    self._lost(f"lost {self.device}: {exc}")
                    self._stop.wait(self.retry_period)
        except Exception as exc:
            traceback.print_exc()
            if self._on_fatal is not None:
                self._on_fatal(exc)
        finally:
            self._shutdown_port()

    def _open(self) -> bool:
        try:
            ser = serial.Serial(self.device, self.baudrate, timeout=READ_TIMEOUT_S,
                                write_timeout=WRITE_TIMEOUT_S, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            msg = f"cannot open {self.device}: {exc}"
            with self._lock:
                self.open_failures += 1
                repeated = msg == self.last_error
                self.last_error = msg
            if not repeated:
                self._log("error", f"{msg}; retrying every {self.retry_period:g} s")
            return False
        self._ser = ser
        try:
            ser.write(mp.stop_command())
            ser.flush()
            time.sleep(0.01)  # frames already in flight arrive before the flush
            ser.reset_input_buffer()
            ser.write(mp.config_request())
            self._write_start()
        except (serial.SerialException, OSError) as exc:
            self._lost(f"lost {self.device} while starting it: {exc}")
            return False
        with self._lock:
            self.decoder.reset()
            self.connected = True
            self.opens += 1
            self.last_error = ""
            self._quiet_since = self._clock()
        period = f"period {self.period_us} us" if self.period_us else "its own period"
        self._log("info", f"opened {self.device}; streaming requested at {period}"
                  + (f" (reconnect {self.opens - 1})" if self.opens > 1 else ""))
        return True

    def _write_start(self) -> None:
        assert self._ser is not None
        if self.period_us:
            self._ser.write(mp.period_command(self.device_id, self.period_us))
        self._ser.write(mp.start_command())

    def _read_once(self) -> None:
        ser = self._ser
        assert ser is not None
        data = ser.read(ser.in_waiting or 1)
        now = self._clock()
        quiet_restarts = 0
        with self._lock:
            frames = self.decoder.feed(data) if data else []
            replies = self.decoder.take_replies()
            if frames:
                self.last_frame_at = now
                self._quiet_since = now
                quiet_restarts, self._quiet_restarts = self._quiet_restarts, 0
        if frames and quiet_restarts:
            self._log("info", f"frames from {self.device} again after {quiet_restarts} "
                      "restarts")
        for item in replies:
            self._reply(item)
        for frame in frames:
            self._on_frame(frame)
        if now - self._quiet_since > self.timeout:
            with self._lock:
                self.restarts += 1
                self._quiet_restarts += 1
                self._quiet_since = now
            if self._quiet_restarts == 1:  # once per quiet spell; the count is in diagnostics
                self._log("warn", f"no frame from {self.device} for {self.timeout:g} s: "
                          f"sending stop, period, start again every {self.timeout:g} s")
            ser.write(mp.stop_command())
            self._write_start()

    def _reply(self, item: mp.ConfigReply | mp.DeviceError) -> None:
        if isinstance(item, mp.DeviceError):
            self._log("warn", f"{self.device} reports error 0x{item.code:02X} {item.text}")
            return
        lengths = [length for _, length in item.sensors]
        level = "info" if lengths == [mp.PAYLOAD_LEN] else "warn"
        self._log(level, f"{self.device} config: protocol {item.version}, device type "
                  f"0x{item.device_type:02X}, sensors "
                  + ", ".join(f"type 0x{t:04X} ({n} bytes)" for t, n in item.sensors)
                  + ("" if level == "info" else f"; expected one of {mp.PAYLOAD_LEN} bytes"))

    def _lost(self, msg: str) -> None:
        with self._lock:
            self.connected = False
            self.last_error = msg
        self._log("error", f"{msg}; reopening every {self.retry_period:g} s")
        self._close_port()

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except (serial.SerialException, OSError):
                pass

    def _shutdown_port(self) -> None:
        if self._ser is not None:
            try:
                self._ser.write(mp.stop_command())
                self._ser.flush()
            except (serial.SerialException, OSError):
                pass
        self._close_port()
        with self._lock:
            self.connected = False


class MyrmexDriverNode(Node):
    """Thin ROS shell around MyrmexLink."""

    def __init__(self) -> None:
        super().__init__("myrmex_driver")
        p = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        device = str(p["device"])
        if not device:
            raise ValueError("device must name the serial port, e.g. /dev/ttyACM0")
        baudrate, device_id, period_us = int(p["baudrate"]), int(p["device_id"]), \
            int(p["period_us"])
        if baudrate <= 0:
            raise ValueError(f"baudrate must be positive, got {baudrate}")
        if not 1 <= device_id <= mp.DID_MAX_SENSOR:
            raise ValueError(f"device_id must be in 1..{mp.DID_MAX_SENSOR}, got {device_id}")
        if period_us:
            mp.period_units(period_us)
        timeout, retry = float(p["timeout"]), float(p["retry_period"])
        if not timeout > 0.0 or not retry > 0.0:
            raise ValueError(f"timeout and retry_period must be positive, got {timeout:g}, "
                             f"{retry:g}")
        lut = mp.load_lut(str(p["lut"]))
        self.frame_id = str(p["frame_id"])
        self.pub = self.create_publisher(Image, "myrmex/raw", qos_profile_sensor_data)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self._last_stamp = 0
        self._diag_prev: tuple[float, int, int] | None = None
        self.link = MyrmexLink(device, baudrate, device_id, period_us, lut, timeout, retry,
                               self._publish, self._log, self._fatal)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._diagnostics)
        self.get_logger().info(
            f"{device} -> {self.pub.topic_name} (mono16 16x16, frame {self.frame_id}); "
            f"sensor id {device_id}, period {period_us} us, LUT {p['lut']}, timeout {timeout:g} s")
        self.link.start()

    def _log(self, level: str, msg: str) -> None:
        log_at(self, level, msg)

    def _fatal(self, exc: BaseException) -> None:
        """The reader thread died of a bug: end the process (exit 1), never a node that looks
        alive and publishes nothing."""
        FAILED.append(exc)
        rclpy.try_shutdown(context=self.context)

    def _publish(self, frame: mp.Frame) -> None:
        ns = self.get_clock().now().nanoseconds
        ns = max(ns, self._last_stamp + 1)  # two frames in one read: stamps still increase
        self._last_stamp = ns
        msg = Image(height=mp.ROWS, width=mp.COLS, encoding=RAW_ENCODING, is_bigendian=0,
                    step=mp.COLS * 2)
        msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        msg.header.frame_id = self.frame_id
        msg.data = frame.values.astype("<u2").tobytes()
        self.pub.publish(msg)

    def _diagnostics(self) -> None:
        s = self.link.snapshot()
        now = time.monotonic()
        rate, new_errors = 0.0, 0
        if self._diag_prev is not None:
            t0, frames0, errors0 = self._diag_prev
            rate = (s["frames"] - frames0) / max(now - t0, 1e-6)
            new_errors = s["checksum_errors"] - errors0
        self._diag_prev = (now, s["frames"], s["checksum_errors"])
        quiet = now - s["last_frame_at"] if s["last_frame_at"] is not None else None
        if not s["connected"]:
            level, message = DiagnosticStatus.ERROR, s["last_error"] or "port not open"
        elif quiet is None or quiet > self.link.timeout:
            level = DiagnosticStatus.WARN
            message = f"no frame for {self.link.timeout:g} s" if quiet is not None \
                else "no frame yet"
        elif new_errors:
            level, message = DiagnosticStatus.WARN, f"{new_errors} checksum errors in the last s"
        else:
            level, message = DiagnosticStatus.OK, f"streaming at {rate:.1f} Hz"
        values = {"frames": s["frames"], "checksum_errors": s["checksum_errors"],
                  "garbage_bytes": s["garbage_bytes"], "unknown_ids": s["unknown_ids"],
                  "rate_hz": f"{rate:.2f}", "reconnects": s["reconnects"],
                  "restarts": s["restarts"], "open_failures": s["open_failures"],
                  "connected": s["connected"], "device": self.link.device}
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status.append(DiagnosticStatus(
            level=level, name=f"{self.get_name()}: Myrmex", hardware_id=self.link.device,
            message=message, values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
        self.pub_diag.publish(msg)

    def destroy_node(self) -> None:
        self.link.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    rc = run_node(MyrmexDriverNode, "myrmex_driver", args)
    if FAILED:
        print(f"myrmex_driver: error: the reader thread failed: {FAILED[0]!r}", file=sys.stderr)
        return 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
