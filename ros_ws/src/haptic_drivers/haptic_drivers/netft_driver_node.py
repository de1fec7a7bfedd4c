"""`netft_driver`: an ATI Net F/T box over RDT as `ft_sensor/wrench`.

Publishes every record of the box's stream as geometry_msgs/WrenchStamped in N and N m (frame
`ft_frame`, stamped with the node clock at arrival: wall time on hardware), sensor-data QoS,
and `diagnostics` (diagnostic_msgs/DiagnosticArray, every `diagnostics_period`): OK, WARN
(waiting for the first record, stale, records lost, late or malformed in the last period) or
ERROR (no answer after the start tries, a status word other than 0), with the counters. No
tare: `ft_adapter` and the glance controller tare.

- Calibration: counts per force and torque, and their units, from `http://address:http_port/
  netftapi2.xml` at start (any unit the box offers, converted to N and N m). Both
  `counts_per_force` and `counts_per_torque` > 0 (counts per N and per N m) skip HTTP. No
  calibration: a clear error and exit 2, since guessed counts give wrong forces.
- Start: a start request (0x0002, infinite samples) every `start_period` until a record comes,
  `start_retries` times; then an error is logged, diagnostics go ERROR, and the request is
  repeated every second for as long as the box stays silent (a box that boots later is
  picked up). Not an exit: the driver's silence is what `wait_for_driver` reports.
- Watchdog: no record for `timeout` s: a warning, diagnostics WARN "stale", the same start
  schedule; records again: an info, OK.
- One receive thread owns the socket (recv with a timeout, so it notices shutdown within
  ~50 ms) and publishes; the executor only runs the diagnostics timer. On shutdown (SIGINT,
  SIGTERM) the thread stops and a stop request (0x0000) goes to the box.
- `receive_buffer` bounds the socket's kernel buffer: a reader that falls behind drops old
  records (counted as lost) instead of publishing ever older ones.
"""

from __future__ import annotations

import socket
import sys
import threading
import time
import urllib.error
import urllib.request
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from haptic_common.messages import wrench_to_msg
from haptic_common.spinning import run_node
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from .netft_rdt import (
    CMD_START_REALTIME,
    CMD_STOP,
    HTTP_PORT,
    INFINITE,
    RDT_PORT,
    RECORD_SIZE,
    Calibration,
    RdtStream,
    StartWatchdog,
    StreamStats,
    encode_request,
    parse_netftapi2,
)

DEFAULTS: dict[str, Any] = {
    "address": "192.168.1.1",  # the box (ATI's factory address)
    "rdt_port": RDT_PORT,  # the box's RDT port
    "http_port": HTTP_PORT,  # the box's web server (netftapi2.xml)
    "http_timeout": 10.0,  # s: reading netftapi2.xml, asked again while the box is silent
    "counts_per_force": 0.0,  # counts per N; > 0 with counts_per_torque: skip HTTP
    "counts_per_torque": 0.0,  # counts per N m
    "ft_frame": "ft_sensor",  # frame id of ft_sensor/wrench
    "timeout": 0.25,  # s without a record: stale (warn, re-send start)
    "start_period": 0.1,  # s between start requests while no record comes
    "start_retries": 10,  # quick start requests before an error (then one per s)
    "diagnostics_period": 1.0,  # s between diagnostics
    "local_port": 0,  # local UDP port (0: any free one)
    "receive_buffer": 65536,  # bytes of kernel receive buffer (0: the OS default)
}
SLOW_RETRY_S = 1.0  # s between start requests once the quick tries are spent
HTTP_LIMIT = 1 << 20  # bytes: netftapi2.xml is a few kB
HTTP_RETRY_S = 0.25  # s between calibration requests to a box that does not answer yet


def check_params(p: dict[str, Any]) -> dict[str, Any]:
    """`p` if every value is usable; ValueError naming the first one that is not."""
    if not str(p["address"]).strip():
        raise ValueError("address must name the box (e.g. 192.168.1.1)")
    for name in ("rdt_port", "http_port"):
        if not 1 <= p[name] <= 65535:
            raise ValueError(f"{name} must be in 1..65535, got {p[name]}")
    if not 0 <= p["local_port"] <= 65535:
        raise ValueError(f"local_port must be in 0..65535, got {p['local_port']}")
    for name in ("http_timeout", "timeout", "start_period", "diagnostics_period"):
        if not p[name] > 0:
            raise ValueError(f"{name} must be > 0 s, got {p[name]}")
    if p["start_retries"] < 1:
        raise ValueError(f"start_retries must be >= 1, got {p['start_retries']}")
    if p["receive_buffer"] < 0:
        raise ValueError(f"receive_buffer must be >= 0 bytes, got {p['receive_buffer']}")
    cpf, cpt = p["counts_per_force"], p["counts_per_torque"]
    if cpf < 0 or cpt < 0 or (cpf > 0) != (cpt > 0):
        raise ValueError(f"counts_per_force and counts_per_torque must both be > 0 (an "
                         f"override) or both 0 (read from the box), got {cpf} and {cpt}")
    return p


def fetch_calibration(address: str, port: int, timeout: float) -> tuple[Calibration, str]:
    """The box's calibration from its netftapi2.xml, and the URL; ValueError if unreadable.

    A box that does not answer yet (still booting, powered after the robot PC) is asked again
    every HTTP_RETRY_S until `timeout` s have passed; a page that does not parse is final.
    """
    url = f"http://{address}:{port}/netftapi2.xml"
    hint = ("; set counts_per_force and counts_per_torque (counts per N and per N m) to run "
            "without HTTP")
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=max(deadline - time.monotonic(),
                                                         HTTP_RETRY_S)) as res:
                text = res.read(HTTP_LIMIT).decode("utf-8", errors="replace")
            break
        except (urllib.error.URLError, OSError, ValueError) as exc:
            if time.monotonic() + HTTP_RETRY_S >= deadline:
                reason = getattr(exc, "reason", exc)
                raise ValueError(f"cannot read the calibration from {url} within {timeout:g} "
                                 f"s: {reason}{hint}") from None
            time.sleep(HTTP_RETRY_S)
    try:
        return parse_netftapi2(text), url
    except ValueError as exc:
        raise ValueError(f"{url}: {exc}{hint}") from None


class NetFtDriverNode(Node):
    """Thin ROS shell: the socket and its thread around RdtStream and StartWatchdog."""

    def __init__(self) -> None:
        super().__init__("netft_driver")
        p = check_params({k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()})
        self.address, self.frame_id = str(p["address"]), str(p["ft_frame"])
        self.rdt_port = int(p["rdt_port"])
        if p["counts_per_force"] > 0:
            self.calibration = Calibration(float(p["counts_per_force"]),
                                           float(p["counts_per_torque"]), "N", "N-m")
            self.calibration_source = "parameters"
        else:
            self.calibration, self.calibration_source = fetch_calibration(
                self.address, int(p["http_port"]), float(p["http_timeout"]))
        self.stream = RdtStream()
        self.watchdog = StartWatchdog(float(p["timeout"]), float(p["start_period"]),
                                      int(p["start_retries"]), SLOW_RETRY_S)
        self.sock = self._open_socket(int(p["local_port"]), int(p["receive_buffer"]))
        self.recv_timeout = min(0.05, float(p["start_period"]) / 2, float(p["timeout"]) / 2)
        self.socket_errors = 0
        self.lock = threading.Lock()
        self._last_diag: StreamStats | None = None
        self._reported_give_up = False
        self._was_stale = False
        self.pub = self.create_publisher(WrenchStamped, "ft_sensor/wrench",
                                         qos_profile_sensor_data)
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.diag_timer = self.create_timer(float(p["diagnostics_period"]), self._diagnose)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._receive, name="netft_rdt", daemon=True)
        c = self.calibration
        self.get_logger().info(
            f"Net F/T {self.address}:{self.rdt_port} -> {self.pub.topic_name} (frame "
            f"{self.frame_id}); calibration from {self.calibration_source}: "
            f"{c.counts_per_force:g} counts/{c.force_unit}, {c.counts_per_torque:g} "
            f"counts/{c.torque_unit}"
            + (f", box rate {c.rdt_rate:g} Hz" if c.rdt_rate else ""))
        self.thread.start()

    def _open_socket(self, local_port: int, rcvbuf: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if rcvbuf:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
            sock.bind(("", local_port))
            sock.connect((self.address, self.rdt_port))  # datagrams from the box only
        except OSError as exc:
            sock.close()
            raise ValueError(f"cannot open UDP to {self.address}:{self.rdt_port} (local port "
                             f"{local_port}): {exc}") from None
        return sock

    # -- the receive thread ----------------------------------------------------------------
    def _send(self, command: int) -> None:
        try:
            self.sock.send(encode_request(command, INFINITE))
        except OSError as exc:  # the box's port closed (ICMP), no route...: retried later
            self.socket_errors += 1
            self.get_logger().warning(f"request to {self.address}:{self.rdt_port} failed: "
                                      f"{exc}", throttle_duration_sec=5.0)

    def _receive(self) -> None:
        self.sock.settimeout(self.recv_timeout)
        log = self.get_logger()
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                start = self.watchdog.poll(now, self.stream.last_time)
            if start:
                self._send(CMD_START_REALTIME)
            self._report_outage(now, log)
            try:
                data = self.sock.recv(RECORD_SIZE + 64)
            except TimeoutError:
                continue
            except OSError as exc:  # ICMP port unreachable from an earlier send
                if self._stop.is_set():
                    return
                self.socket_errors += 1
                log.warning(f"receive from {self.address}:{self.rdt_port} failed: {exc}",
                            throttle_duration_sec=5.0)
                self._stop.wait(self.recv_timeout)
                continue
            stamp = self.get_clock().now().to_msg()
            with self.lock:
                rec = self.stream.accept(data, time.monotonic())
            if rec is None:
                continue
            force, torque = self.calibration.to_wrench(rec.counts)
            msg = WrenchStamped(wrench=wrench_to_msg(force, torque))
            msg.header.stamp = stamp
            msg.header.frame_id = self.frame_id
            try:
                self.pub.publish(msg)
            except Exception:  # rclpy shut down under this thread (SIGINT): stop quietly
                if self.context.ok():
                    raise
                return
            if rec.status:
                log.warning(f"the box reports status 0x{rec.status:08x} "
                            f"({self.stream.status_errors} records so far)",
                            throttle_duration_sec=5.0)

    def _report_outage(self, now: float, log) -> None:
        """Log each outage once: stale, given up, recovered."""
        last = self.stream.last_time
        stale = self.watchdog.stale(now, last)
        if stale and not self._was_stale:
            log.warning(f"no record from {self.address}:{self.rdt_port} for "
                        f"{self.watchdog.timeout:g} s: stale; re-sending the start request")
        elif self._was_stale and not stale:
            log.info(f"records from {self.address}:{self.rdt_port} again "
                     f"({self.watchdog.restarts} outage(s) so far)")
            self._reported_give_up = False
        self._was_stale = stale
        if self.watchdog.given_up(now) and not self._reported_give_up:
            self._reported_give_up = True
            log.error(f"no RDT record from {self.address}:{self.rdt_port} after "
                      f"{self.watchdog.tries} start requests: check the address, the box's "
                      f"power and network, RDT enabled; still trying every {SLOW_RETRY_S:g} s")
        if not self.watchdog.outage:
            self._reported_give_up = False

    # -- diagnostics -----------------------------------------------------------------------
    def _diagnose(self) -> None:
        now = time.monotonic()
        with self.lock:
            s = self.stream.stats(now)
            age = self.stream.age(now)
            wd, last = self.watchdog, self.stream.last_time
            stale, never, given_up = wd.stale(now, last), last is None, wd.given_up(now)
        prev, self._last_diag = self._last_diag, s
        grew = {k: getattr(s, k) - (getattr(prev, k) if prev else 0)
                for k in ("lost", "out_of_order", "bad_size", "status_errors")}
        level, problems = DiagnosticStatus.OK, []
        if never and given_up:
            level = DiagnosticStatus.ERROR
            problems.append(f"no record after {wd.tries} start requests")
        elif never:
            level = DiagnosticStatus.WARN
            problems.append("waiting for the first record")
        if grew["status_errors"] > 0:
            level = DiagnosticStatus.ERROR
            problems.append(f"box status 0x{s.last_status:08x}")
        if stale:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f"stale: no record for {age:.2f} s")
        for key, what in (("lost", "lost"), ("out_of_order", "late or duplicate"),
                          ("bad_size", "malformed")):
            if grew[key] > 0:
                level = max(level, DiagnosticStatus.WARN)
                problems.append(f"{grew[key]} {what}")
        c = self.calibration
        values = {
            "received": s.received, "lost": s.lost, "out_of_order": s.out_of_order,
            "bad_size": s.bad_size, "status_errors": s.status_errors,
            "last_status": f"0x{s.last_status:08x}", "rate_hz": f"{s.rate_hz:.1f}",
            "box_rate_hz": f"{c.rdt_rate:g}" if c.rdt_rate else "unknown",
            "restarts": wd.restarts, "start_requests": wd.starts,
            "stream_restarts": s.stream_restarts, "socket_errors": self.socket_errors,
            "stale": str(stale).lower(),
            "last_record_age_s": "none" if age is None else f"{age:.3f}",
            "calibration": self.calibration_source,
            "counts_per_force": f"{c.counts_per_force:g} per {c.force_unit}",
            "counts_per_torque": f"{c.counts_per_torque:g} per {c.torque_unit}",
        }
        status = DiagnosticStatus(
            level=level, name=f"{self.get_name()}: Net F/T {self.address}",
            hardware_id=f"{self.address}:{self.rdt_port}",
            message="; ".join(problems) if problems else f"streaming at {s.rate_hz:.0f} Hz",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        out = DiagnosticArray(status=[status])
        out.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(out)

    def destroy_node(self) -> None:
        """Stop the thread, tell the box to stop streaming, close the socket."""
        self._stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=2.0)
        self._send(CMD_STOP)
        self.sock.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(NetFtDriverNode, "netft_driver", args)


if __name__ == "__main__":
    sys.exit(main())
