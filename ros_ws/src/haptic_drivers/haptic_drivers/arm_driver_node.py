"""The one arm-driver shell: the driver contract's face (docs/driver_contract.md) over a backend.

The shell owns everything the contract says about topics and commands, so the MuJoCo sim, the
mock and the LWR4 over FRI (`arm_backend.ArmBackend`) share one implementation of it:
`joint_states`, `ft_sensor/wrench` (backends that carry the F/T sensor), `tactile/image`
(backends with a tactile rate), `/clock` (backends with their own clock), the CommandGuard
before any backend, the stale-command hold, the lockstep stamp rule and `driver/info`.

Lockstep (a backend with `lockstep` true): the backend advances one state period per command
that answers a new state. A command stamped like one that already made a step (the
controller's immediate command on a new target, its answer to a re-published state) updates
the command without a step: each state is answered once, so exactly one command circulates
per state and runs repeat. Unstamped commands (stamp 0) step each; a refused command answers
its state too (the last good command is held and time goes on: a frozen clock would stall the
graph). With `lockstep_lag: 1` the first command also grants one step ahead, so the command
answering state k is applied from state k+1 (a real FRI cycle's latency): the controller
computes while the backend steps. While no work comes for `lockstep_republish_period` s (wall)
the held state is published again, same stamps.

Threads: the main thread runs the cycle loop and owns the backend; an EventsExecutor spins in a
background thread and hands commands and service requests over through a queue, so the loop
never pays for an idle `spin_once` and callbacks never race a cycle.
"""

from __future__ import annotations

import copy
import math
import queue
import time
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import WrenchStamped
from haptic_common.messages import image_to_msg, stamp, to_seconds
from haptic_common.spinning import build, init, run_loop_node
from haptic_common.validation import STAMP_TOLERANCE, check_command_stamp
from haptic_description.command_guard import CommandGuard
from haptic_description.kinematics import Kinematics
from haptic_description.robot import default_robot
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState

from .arm_backend import ArmBackend, ArmState

SERVICE_TIMEOUT_S = 5.0  # s wall: a service handed to the cycle loop waits this long
CYCLE_TIMEOUT_S = 0.1  # s wall: a free-running backend's longest wait for its next cycle (the
# loop looks at shutdown, queued work and stale commands at least this often)
# The parameters the shell reads itself, with the values it uses when a driver's `defaults` do
# not name them (a driver declares only those that mean something for it: the FRI driver has
# no lockstep and no tactile frame).
SHELL_DEFAULTS: dict[str, object] = {
    "lockstep_lag": 0, "lockstep_republish_period": 0.1,
    "ft_frame": "ft_sensor", "tactile_frame": "myrmex_sensor",
}

# (work, its future for a service, the command's stamp (s) or None)
Work = tuple[Callable[[], Any], Future | None, float | None]


class ArmDriverNode(Node):
    """The contract's topics, services and command checks around one ArmBackend."""

    def __init__(self, node_name: str, defaults: Mapping[str, object],
                 make_backend: Callable[[dict[str, object], Any], ArmBackend]) -> None:
        super().__init__(node_name)
        p = {k: self.declare_parameter(k, v).value for k, v in defaults.items()}
        own = {k: p.get(k, v) for k, v in SHELL_DEFAULTS.items()}
        self.lockstep_lag = int(own["lockstep_lag"])
        if self.lockstep_lag not in (0, 1):
            raise ValueError(f"lockstep_lag must be 0 or 1, got {own['lockstep_lag']}")
        self.republish_period = float(own["lockstep_republish_period"])
        if not (math.isfinite(self.republish_period) and self.republish_period > 0):
            raise ValueError("lockstep_republish_period must be > 0 and finite, got "
                             f"{own['lockstep_republish_period']}")
        self.frames = {k: str(own[k]) for k in ("ft_frame", "tactile_frame")}
        self.backend = make_backend({k: v for k, v in p.items() if k not in SHELL_DEFAULTS},
                                    self.get_logger())
        try:
            self._setup()
        except BaseException:
            self.backend.close()
            raise

    def _setup(self) -> None:
        b = self.backend
        guard = getattr(b, "command_guard", None)
        self.guard: CommandGuard = guard if guard is not None else CommandGuard.for_robot(
            Kinematics.from_description(), default_robot())
        self.rejected_commands = 0
        self._work: queue.SimpleQueue[Work] = queue.SimpleQueue()
        self._time = 0.0  # s driver time: the newest state (a lockstep command's stamp bound)
        self._stepped_stamp = -math.inf  # stamp of the last command that made a step
        self._ahead = 0  # steps still granted without a new command (lockstep_lag)
        self._primed = False  # the lag's step ahead was granted
        self._closed = False

        sensor_qos = qos_profile_sensor_data
        self.pub_clock = self.create_publisher(
            Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)) \
            if b.clock else None
        self.pub_joints = self.create_publisher(JointState, "joint_states", sensor_qos)
        self.pub_wrench = self.create_publisher(WrenchStamped, "ft_sensor/wrench", sensor_qos) \
            if b.carries_wrench else None
        self.pub_tactile = self.create_publisher(Image, "tactile/image", sensor_qos) \
            if b.carries_tactile else None
        self.create_subscription(JointImpedanceCommand, "joint_impedance_command",
                                 self._on_command, 10)
        self.create_service(GetDriverInfo, "driver/info", self._on_driver_info)
        # messages are reused (their construction dominated the publishing cost)
        self._joint_msg = JointState(name=list(self.guard.joints))
        self._clock_msg = Clock()
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = self.frames["ft_frame"]
        self._image_msg: Image | None = None
        b.attach(self, self)

    # ------------------------------------------------------------------ DriverShell
    def submit(self, fn: Callable[[], Any], wait: bool) -> Any:
        """Run fn in the cycle thread (between cycles); wait: its result, or its exception
        raised here (TimeoutError when the loop does not answer in SERVICE_TIMEOUT_S)."""
        fut: Future | None = Future() if wait else None
        self._work.put((fn, fut, None))
        return fut.result(timeout=SERVICE_TIMEOUT_S) if fut else None

    def restart(self, driver_time: float | None = None) -> None:
        """Forget the last accepted command and the lockstep bookkeeping (after a reset);
        `driver_time`: the backend's clock now (a sim reset: 0), the bound of a lockstep
        command's stamp until the next state."""
        self.guard.reset()
        self._stepped_stamp, self._ahead, self._primed = -math.inf, 0, False
        if driver_time is not None:
            self._time = float(driver_time)

    def wait(self, seconds: float) -> None:
        """Sleep `seconds`, running queued work (commands, service calls) as it comes: a paced
        free-running backend sleeps here, so a command that arrives while it waits applies
        from its next cycle. Lockstep: a plain sleep (its work waits for the lockstep rule)."""
        if self.backend.lockstep:
            time.sleep(max(0.0, seconds))
            return
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            try:
                fn, fut, _ = self._work.get(timeout=left)
            except queue.Empty:
                return
            self._run(fn, fut)

    # ------------------------------------------------------------------ executor thread side
    def _on_command(self, msg: JointImpedanceCommand) -> None:
        st = msg.header.stamp
        self._work.put((lambda: self._command(msg), None, st.sec + st.nanosec * 1e-9))

    def _on_driver_info(self, _req, res: GetDriverInfo.Response) -> GetDriverInfo.Response:
        b = self.backend
        res.driver, res.mode = self.get_name(), b.mode
        self.guard.describe(res)
        res.command_timeout = self.guard.timeout
        res.state_rate, res.tactile_rate = float(b.state_rate), float(b.tactile_rate)
        res.lockstep, res.rejected_commands = bool(b.lockstep), self.rejected_commands
        try:
            status = self.submit(b.status, wait=True)
        except TimeoutError:
            status = {"driver_loop": "did not answer in time"}
        res.status = [KeyValue(key=str(k), value=str(v)) for k, v in status.items()]
        return res

    # ------------------------------------------------------------------ cycle thread side
    def _command(self, msg: JointImpedanceCommand) -> bool:
        """Check a command and hand it to the backend; a bad one (CommandGuard, or one the
        backend cannot express) is refused, never clamped, and the last one held."""
        try:
            if self.backend.lockstep:
                check_command_stamp(to_seconds(msg.header.stamp), self._time)
            trial = copy.copy(self.guard)  # the guard takes the command only once applied
            ok = trial.check(msg.name, msg.position, msg.stiffness, msg.damping, msg.torque,
                             measured=self.backend.measured(), now=time.monotonic())
            self.backend.apply(ok.q, ok.stiffness, ok.damping)
        except ValueError as exc:
            self.rejected_commands += 1
            self.get_logger().error(f"rejected joint command (holding the last one): {exc}",
                                    throttle_duration_sec=1.0)
            return False
        self.guard = trial
        return True

    def _hold_if_stale(self) -> None:
        """No command for command_timeout s (wall: the commands come from a wall-clocked
        stream, and a sim running faster than real time must not call them stale): hold the
        measured position. Lockstep never gets here (it waits for commands)."""
        if self.guard.stale(time.monotonic()):
            self.backend.hold()
            self.get_logger().warning(f"no joint command for {self.guard.timeout:g} s: "
                                      "holding the measured position")

    def _run(self, fn: Callable[[], Any], fut: Future | None) -> Any:
        try:
            result = fn()
        except Exception as exc:
            if fut is None:
                raise
            fut.set_exception(exc)
            return None
        if fut is not None:
            fut.set_result(result)
        return result

    def _drain(self) -> None:
        while True:
            try:
                fn, fut, _ = self._work.get_nowait()
            except queue.Empty:
                return
            self._run(fn, fut)

    def _lockstep_command(self) -> bool:
        """Wait for the next queued work; True when it was a command that makes a step (see
        the module docstring), False for a service call, a command (good or refused) for a
        state already answered, or nothing for lockstep_republish_period (then the held state
        is published again, same stamps)."""
        try:
            fn, fut, st = self._work.get(timeout=self.republish_period)
        except queue.Empty:
            self.publish(self.backend.state())
            return False
        self._run(fn, fut)
        if fut is not None:
            return False
        # a stamped command answers the state of its stamp (a later stamp answers none:
        # refused in _command, never recorded)
        if st and st <= self._time + STAMP_TOLERANCE:
            if st <= self._stepped_stamp + 1e-9:
                return False
            self._stepped_stamp = st
        if not self._primed:
            self._ahead, self._primed = self.lockstep_lag, True
        return True

    def step(self) -> bool:
        """One iteration of the cycle loop; True when a state was published."""
        if self.backend.lockstep:
            if self._ahead > 0:  # lockstep_lag: a step on the command in force
                self._ahead -= 1
            elif not self._lockstep_command():
                return False
        else:
            self._drain()
            self._hold_if_stale()
        state = self.backend.cycle(CYCLE_TIMEOUT_S)
        if state is None:
            return False
        self.publish(state)
        return True

    def run(self) -> None:
        """The cycle loop (main thread) until rclpy shuts down; the state before any command
        first (the contract's start: publish, then hold until commanded)."""
        self.publish(self.backend.state())
        while rclpy.ok():
            self.step()

    def publish(self, state: ArmState) -> None:
        """Publish one state on every topic this backend has, all with its stamp."""
        ts = stamp(state.time)
        self._time = state.time
        if self.pub_clock is not None:
            self._clock_msg.clock = ts
            self.pub_clock.publish(self._clock_msg)
        js = self._joint_msg
        js.header.stamp = ts
        js.position = state.position.tolist()
        js.velocity = state.velocity.tolist()
        js.effort = state.effort.tolist()
        self.pub_joints.publish(js)
        if self.pub_wrench is not None and state.force is not None:
            w = self._wrench_msg
            w.header.stamp = ts
            w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = state.force.tolist()
            w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = state.torque.tolist()
            self.pub_wrench.publish(w)
        if self.pub_tactile is not None and state.image is not None:
            img = np.ascontiguousarray(state.image, dtype=np.float32)
            msg = self._image_msg
            if msg is None or (msg.height, msg.width) != img.shape:
                msg = self._image_msg = image_to_msg(img, self.frames["tactile_frame"], 0.0)
            msg.header.stamp = ts
            msg.data = img.tobytes()
            self.pub_tactile.publish(msg)

    def close(self) -> None:
        """Release the backend (once)."""
        if not self._closed:
            self._closed = True
            self.backend.close()


def run_driver(node_name: str, defaults: Mapping[str, object],
               make_backend: Callable[[dict[str, object], Any], ArmBackend],
               args: list[str] | None = None,
               errors: tuple[type[BaseException], ...] = (ValueError, OSError)) -> int:
    """Declare the shell's own parameters and the backend's `defaults` (ROS parameters), build
    the backend with make_backend(values_of_the_backend_parameters, node_logger), run the cycle
    loop until shutdown (SIGINT/SIGTERM), close the backend. Exit 2 (with a clear one-line error)
    on a bad parameter or when make_backend raises one of `errors`; 0 on a clean stop.

    `defaults` are every parameter of the driver: those named in SHELL_DEFAULTS are the
    shell's (declared with the driver's default; one the driver leaves out keeps
    SHELL_DEFAULTS' value, undeclared), the others go to make_backend. 1: a callback raised."""
    if not init(node_name, args):  # a missing or malformed params file
        return 2
    node = build(lambda: ArmDriverNode(node_name, defaults, make_backend), node_name, args,
                 errors)  # a bad parameter, or an unknown one in a file
    if node is None:
        return 2
    return run_loop_node(node)
