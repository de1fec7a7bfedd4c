"""The stack through the three wire protocols: the real drivers (fri_driver, netft_driver,
myrmex_driver) against the emulators, with the unchanged adapters, controllers and agent."""

from __future__ import annotations

import signal
import subprocess
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from ham_learning.paths import default_models_dir
from haptic_bringup.emulation import with_emulator
from haptic_bringup.graph_spec import load_graph
from haptic_bringup.processes import resolve_executable
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState


def test_the_emulated_drivers_meet_the_contract_with_motion() -> None:
    out = subprocess.run(["driver_conformance", "driver_robot", "--emulate", "--allow-motion"],
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "8 passed" in out.stdout


@pytest.mark.skipif(not (default_models_dir() / "ham_g03.pt").is_file(), reason="no models")
def test_the_agent_identifies_the_four_objects_through_the_wire_protocols(ros_graph) -> None:
    """`haptic_launch robot --emulate` and `identify_cli`, as the README runs them."""
    launch = subprocess.Popen([str(resolve_executable("haptic_bringup", "haptic_launch")),
                               "robot", "--emulate"], env=ros_graph.env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log: list[str] = []
    reader = threading.Thread(target=lambda: log.extend(launch.stdout), daemon=True)
    reader.start()
    try:
        # as an operator would: glance once FRI is in command mode (before it, the answers
        # mirror the KRC, so a glance's motion would end DEVIATION at once)
        deadline = time.monotonic() + 90
        while not any("FRI command mode, drives on" in line for line in log):
            assert time.monotonic() < deadline and launch.poll() is None, "".join(log)[-4000:]
            time.sleep(0.2)
        cli = subprocess.run([str(resolve_executable("ham_agent", "identify_cli")),
                              "--glances", "3"], env=ros_graph.env, capture_output=True,
                             text=True, timeout=240)
    finally:
        launch.send_signal(signal.SIGINT)
        try:
            launch.wait(timeout=30)
        except subprocess.TimeoutExpired:
            launch.kill()
            launch.wait()
        reader.join(timeout=5)
    text = "".join(log)
    assert cli.returncode == 0, cli.stdout[-3000:] + text[-4000:]
    assert "4/4 right" in cli.stdout, cli.stdout
    assert "rejected joint command" not in text, text[-4000:]  # every gain FRI can express
    assert launch.returncode == 0, text[-3000:]


# ------------------------------------------------------------------------------ faults
class Watch:
    """What the drivers publish, as the test node sees it."""

    def __init__(self, g) -> None:
        self.g = g
        self.states: list[tuple[float, np.ndarray]] = []
        self.names: list[str] = []
        self.images = 0
        self.myrmex: list[dict[str, str]] = []  # myrmex_driver's diagnostics, 1 Hz
        node = g.node
        node.create_subscription(JointState, "/joint_states", self._state,
                                 qos_profile_sensor_data)
        node.create_subscription(Image, "/tactile/image", self._image, qos_profile_sensor_data)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 10)
        self.pub = node.create_publisher(JointImpedanceCommand, "/joint_impedance_command", 10)
        self.params = g.client(SetParameters, "/haptic_emulator/set_parameters", timeout=30)
        self.info = g.client(GetDriverInfo, "/driver/info", timeout=60)

    def _state(self, m: JointState) -> None:
        self.names = list(m.name)
        self.states.append((time.monotonic(), np.array(m.position)))

    def _image(self, _m: Image) -> None:
        self.images += 1

    def _diag(self, m: DiagnosticArray) -> None:
        self.myrmex += [{kv.key: kv.value for kv in s.values} for s in m.status
                        if s.name.startswith("myrmex_driver")]

    def q(self) -> np.ndarray:
        return self.states[-1][1]

    def silent_for(self, seconds: float) -> bool:
        return bool(self.states) and time.monotonic() - self.states[-1][0] > seconds

    def status(self) -> dict[str, str]:
        res = self.g.call(self.info, GetDriverInfo.Request())
        return {kv.key: kv.value for kv in res.status}

    def wait_fri(self, state: str, timeout: float) -> None:
        """Poll driver/info (5 Hz) until FRI is in `state`."""
        deadline = time.monotonic() + timeout
        while (st := self.status()).get("fri_state") != state:
            if time.monotonic() > deadline:
                raise AssertionError(f"FRI not in {state} within {timeout} s: {st}")
            pause = time.monotonic() + 0.2
            self.g.spin_until(lambda p=pause: time.monotonic() > p, 5, "a pause")

    def fault(self, name: str, value: bool | float) -> None:
        v = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value) \
            if isinstance(value, bool) else \
            ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        res = self.g.call(self.params, SetParameters.Request(
            parameters=[Parameter(name=name, value=v)]))
        assert res.results[0].successful, res.results[0].reason

    def command(self, q: np.ndarray) -> None:
        self.pub.publish(JointImpedanceCommand(name=self.names, position=[float(v) for v in q]))


def drive_to(w: Watch, target: np.ndarray, timeout: float = 10.0) -> None:
    """Stream the command at 125 Hz until the arm is there (or time runs out)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        w.command(target)
        w.g.executor.spin_once(timeout_sec=0.008)
        if np.abs(w.q() - target).max() < 0.005:
            return
    raise AssertionError(f"the arm did not reach {target}: at {w.q()}")


def test_faults_end_safe_are_counted_and_recover(ros_graph) -> None:
    g = ros_graph
    for n in with_emulator(load_graph("driver_robot"), g.domain_id).nodes:
        g.start(n.name, n.package, n.executable, params=n.params, parameters=n.parameters,
                remappings=n.remappings)
    w = Watch(g)
    g.spin_until(lambda: len(w.states) > 50 and w.images > 50, 60, "joint states and images")
    w.wait_fri("command", 30)

    # the KRC stops (friClose): no state, and the command sent meanwhile never moves the arm
    home = w.q().copy()
    drive_to(w, home)
    w.fault("krc.stopped", True)
    g.spin_until(lambda: w.silent_for(0.3), 5, "joint_states to stop with the KRC")
    moved = home + np.array([0, 0, 0, 0, 0, 0, 0.1])
    for _ in range(50):
        w.command(moved)
        g.executor.spin_once(timeout_sec=0.01)
    st = w.status()
    assert st["link"] == "down" and int(st["link_losses"]) >= 1, st
    w.fault("krc.stopped", False)
    g.spin_until(lambda: not w.silent_for(0.1), 10, "joint_states again")
    t_back = time.monotonic()
    g.spin_until(lambda: time.monotonic() - t_back > 1.0, 5, "a second of states")
    assert np.abs(w.q() - home).max() < 0.01, "the arm moved to a command sent while down"
    # recovery: back in command mode, a fresh command is obeyed
    w.wait_fri("command", 30)
    drive_to(w, home + np.array([0, 0, 0, 0, 0, 0, 0.05]))

    # Myrmex checksum errors: dropped and counted, the images keep coming
    w.fault("myrmex.checksum_error", 0.3)
    g.spin_until(lambda: int(w.myrmex[-1]["checksum_errors"]) > 20, 10, "checksum errors counted")
    images = w.images
    g.spin_until(lambda: w.images > images + 40, 5, "images despite the errors")
    w.fault("myrmex.checksum_error", 0.0)

    def clean() -> bool:  # a second without a new error, at the full rate
        a, b = w.myrmex[-2:] if len(w.myrmex) > 1 else ({}, {"checksum_errors": -1})
        return a.get("checksum_errors") == b["checksum_errors"] and float(b["rate_hz"]) > 100

    g.spin_until(clean, 10, "a clean stream again")

    # KRC packet loss drops the quality: the driver holds the measured position, counted
    w.fault("krc.loss", 0.5)
    w.wait_fri("monitor", 15)
    q = w.q().copy()
    for _ in range(100):
        w.command(q + np.array([0, 0, 0, 0, 0, 0, 0.05]))
        g.executor.spin_once(timeout_sec=0.01)
    assert np.abs(w.q() - q).max() < 0.01, "the arm followed commands in monitor mode"
    w.fault("krc.loss", 0.0)
    w.wait_fri("command", 30)
