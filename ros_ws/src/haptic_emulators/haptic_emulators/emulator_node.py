"""`haptic_emulator`: the paper's three devices on 127.0.0.1, served from one MuJoCo world.

A KRC2 speaking FRI 1.x over UDP (`krc_udp.KrcEmulator`), an ATI Net F/T box speaking RDT with
its `netftapi2.xml` over HTTP (`netft_box.NetFtBox`) and a Myrmex V2 on a pty pair
(`myrmex_device.MyrmexDevice`, reachable at the `myrmex_link` symlink as udev's would be), all
backed by the haptic_sim world stepped in real time (`world_loop.RealTimeWorld`). The real
drivers (fri_driver, netft_driver, myrmex_driver) talk to it exactly as to the hardware.

ROS here is only the operator's side of a real lab, for tests and demos: `sim/place_object`
(the operator placing an object), `diagnostics` (each device's counters, 1 Hz) and the fault
parameters `krc.*`, `netft.*`, `myrmex.*` (settable at run time: `loss`, `delay`, ... as the
devices' fault dataclasses name them).

Threads: the main thread owns the world and steps it; the ROS executor spins in a background
thread and hands work over through a queue (as sim_node does).
"""

from __future__ import annotations

import dataclasses
import os
import queue
import sys
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from haptic_common.spinning import build, init, run_loop_node
from haptic_description.robot import default_robot
from haptic_msgs.srv import PlaceObject
from haptic_sim.simulator import HapticSimulator
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from .arm_physics import MujocoArm
from .krc_udp import KrcEmulator
from .myrmex_device import MyrmexDevice
from .netft_box import NetFtBox
from .world_loop import RealTimeWorld

SERVICE_TIMEOUT_S = 5.0
DIAGNOSTICS_PERIOD_S = 1.0
# Parameters and their defaults; config/emulator.yaml restates them (a test keeps them equal).
DEFAULTS: dict[str, object] = {
    "world_file": "", "seed": 0,
    "address": "127.0.0.1",
    "fri_remote_port": 49938, "fri_period": 0.0,
    "netft_rdt_port": 49152, "netft_http_port": 8080, "netft_rate": 125.0,
    "counts_per_force": 1000000, "counts_per_torque": 1000000,
    "myrmex_link": "/tmp/haptic_myrmex", "myrmex_frame_rate": 125.0,
    "max_lag": 0.05,
}
DEVICES = ("krc", "netft", "myrmex")
# s a thread may hold the GIL while another waits (CPython: 5 ms): the world loop must keep to
# its 1 ms physics steps and the KRC's period while the ROS thread serves diagnostics
GIL_SWITCH_INTERVAL_S = 0.0002


class EmulatorNode(Node):
    """Thin ROS shell around RealTimeWorld and its three devices."""

    def __init__(self) -> None:
        super().__init__("haptic_emulator")
        p = {name: self.declare_parameter(name, default).value
             for name, default in DEFAULTS.items()}
        self.sim = HapticSimulator(p["world_file"] or None, seed=int(p["seed"]))
        period = float(p["fri_period"]) or float(default_robot().robot["cycle_time"])
        address = str(p["address"])
        self.devices: dict[str, Any] = {}
        self.link = Path(str(p["myrmex_link"]))
        try:
            self.devices["krc"] = KrcEmulator(MujocoArm(self.sim), address=address,
                                              remote_port=int(p["fri_remote_port"]),
                                              period=period)
            self.devices["netft"] = NetFtBox(
                address=address, rdt_port=int(p["netft_rdt_port"]),
                http_port=int(p["netft_http_port"]), counts_per_force=int(p["counts_per_force"]),
                counts_per_torque=int(p["counts_per_torque"]), rate=float(p["netft_rate"]))
            self.devices["myrmex"] = MyrmexDevice(frame_rate=float(p["myrmex_frame_rate"]),
                                                  seed=int(p["seed"]))
            _point_link(self.link, self.devices["myrmex"].path)
        except BaseException:
            self.close()
            raise
        self.world = RealTimeWorld(self.sim, self.devices["krc"], self.devices["netft"],
                                   self.devices["myrmex"], ft_rate=float(p["netft_rate"]),
                                   tactile_rate=float(p["myrmex_frame_rate"]),
                                   max_lag=float(p["max_lag"]), clock=time.monotonic)
        self._work: queue.SimpleQueue[tuple[Callable[[], Any], Future]] = queue.SimpleQueue()
        for dev in DEVICES:  # faults from the start too (a params file may set them)
            faults = self.devices[dev].faults
            self.devices[dev].set_faults(**{
                f.name: self.declare_parameter(f"{dev}.{f.name}", getattr(faults, f.name)).value
                for f in dataclasses.fields(type(faults))})
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_service(PlaceObject, "sim/place_object", self._on_place)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self.get_logger().info(
            f"KRC -> {address}:{p['fri_remote_port']} every {period * 1e3:g} ms; Net F/T RDT "
            f"{address}:{self.devices['netft'].rdt_port} (http {self.devices['netft'].http_port})"
            f" at {p['netft_rate']:g} Hz; Myrmex {self.link} -> {self.devices['myrmex'].path} "
            f"at {p['myrmex_frame_rate']:g} Hz")

    # ------------------------------------------------------------------ executor thread side
    def _submit(self, fn: Callable[[], Any]) -> Any:
        fut: Future = Future()
        self._work.put((fn, fut))
        return fut.result(timeout=SERVICE_TIMEOUT_S)

    def _on_place(self, req: PlaceObject.Request, res: PlaceObject.Response):
        def place() -> str:
            self.sim.place_object(req.object or None, req.zone, req.dx, req.dy, req.dyaw)
            return f"placed {req.object or 'nothing'} in {req.zone}"

        try:
            res.message, res.success = self._submit(place), True
        except (ValueError, TimeoutError) as exc:
            res.success, res.message = False, str(exc) or "the world loop did not answer"
        if res.success:  # one call site per severity: rclpy's logger refuses a mix
            self.get_logger().info(res.message)
        else:
            self.get_logger().warning(res.message)
        return res

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Faults on demand: `krc.loss` etc. go to the device, checked by it; the rest of the
        parameters are fixed once the devices are open."""
        changes: dict[str, dict[str, object]] = {}
        for prm in params:
            dev, _, field = prm.name.partition(".")
            if dev not in DEVICES or not field:
                return SetParametersResult(successful=False,
                                           reason=f"{prm.name} is fixed at start")
            changes.setdefault(dev, {})[field] = prm.value
        try:
            self._submit(lambda: [self.devices[d].set_faults(**kw) for d, kw in changes.items()])
        except (ValueError, TypeError, TimeoutError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.get_logger().warning(f"faults now: {changes}")
        return SetParametersResult(successful=True)

    def _publish_diagnostics(self) -> None:
        try:
            parts = self._submit(lambda: {"world": self.world.status(),
                                          **{d: self.devices[d].status() for d in DEVICES}})
        except TimeoutError:
            return
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        for name, values in parts.items():
            msg.status.append(DiagnosticStatus(
                level=DiagnosticStatus.OK, name=f"{self.get_name()}/{name}",
                hardware_id=f"emulated {name}", message="emulated",
                values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()]))
        self.pub_diag.publish(msg)

    # ------------------------------------------------------------------ world thread side
    def run(self) -> None:
        """The real-time loop (main thread) until rclpy shuts down."""
        while rclpy.ok():
            while True:
                try:
                    fn, fut = self._work.get_nowait()
                except queue.Empty:
                    break
                try:
                    fut.set_result(fn())
                except Exception as exc:
                    fut.set_exception(exc)
            self.world.run_due(time.monotonic())
            wait = self.world.next_due() - time.monotonic()
            if wait > 0:
                time.sleep(wait)

    def close(self) -> None:
        for dev in self.devices.values():
            dev.close()
        if self.link.is_symlink():
            self.link.unlink()


def _point_link(link: Path, target: str) -> None:
    """Point `link` at `target` atomically (a udev rule's stable name for the device)."""
    if link.exists() and not link.is_symlink():
        raise ValueError(f"myrmex_link {link} exists and is not a symlink: refusing to replace")
    tmp = link.with_name(f".{link.name}.{os.getpid()}")
    os.symlink(target, tmp)
    os.replace(tmp, link)


def main(args: list[str] | None = None) -> int:
    if not init("haptic_emulator", args):
        return 2
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    node = build(EmulatorNode, "haptic_emulator", args, errors=(ValueError, OSError))
    if node is None:
        return 2
    return run_loop_node(node)


if __name__ == "__main__":
    sys.exit(main())
