"""`sim_node`: the MuJoCo world as a ROS 2 node, standing where the robot and sensor drivers stand.

Publishes what the real drivers publish (`/clock`, `joint_states`, `ft_sensor/wrench`,
`tactile/image`) and takes what the KUKA takes in joint-impedance mode
(`joint_impedance_command`). Sim-only services live under `sim/` so nothing above depends on
them in normal operation. `/tf_static` (transient local) holds world -> `table` and world ->
`object/<name>` for every object where it is (placed, or parked out of the way), published
again, the full set, after each placement and reset: viewers draw the scene from it.

Lockstep (`lockstep: true`): physics advances one state period per command that answers a new
state. A command stamped like one that already made a step (the controller's immediate command
on a new target, its answer to a re-published state) updates the command without a step: each
state is answered once, so exactly one command circulates per state and runs repeat (before,
every target added a circulating command: after a few glances commands were applied 3-6
periods after the state they answered). Unstamped commands (stamp 0) step each. With
`lockstep_lag: 1` the first command also grants one step ahead, so the command answering state
k is applied from state k+1 (a real FRI cycle's latency): the controller computes while the
physics steps, on two cores 1.4x the glances/s of `lockstep_lag: 0` (the plain loop's
`command_lag` runs the same schedule).

Threads: the main thread owns the simulator and steps it; an EventsExecutor spins in a
background thread and hands commands and service requests over through a queue, so the
physics loop never pays for an idle `spin_once` and callbacks never race a step.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped, TransformStamped, WrenchStamped
from haptic_common.messages import image_to_msg, pose_to_msg, stamp, to_seconds
from haptic_common.spinning import build, events_executor, init, spin_events
from haptic_common.validation import STAMP_TOLERANCE, check_command_stamp
from haptic_description.command_guard import CommandGuard
from haptic_description.kinematics import Kinematics
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo, GetSimInfo, PlaceObject, ResetSim
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from tf2_msgs.msg import TFMessage

from .pacing import Pacer
from .simulator import HapticSimulator

SERVICE_TIMEOUT_S = 5.0
# Parameters and their defaults; config/sim.yaml restates them with units and reasons (a test
# keeps the two equal).
DEFAULTS: dict[str, object] = {
    "world_file": "", "seed": 0, "real_time_factor": 0.0, "lockstep": False, "lockstep_lag": 0,
    "state_rate": 125.0, "tactile_rate": 125.0, "lockstep_republish_period": 0.1,
    "world_frame": "world", "ft_frame": "ft_sensor", "tactile_frame": "myrmex_sensor",
}


class SimNode(Node):
    """Thin ROS shell around HapticSimulator."""

    def __init__(self) -> None:
        super().__init__("haptic_sim")
        p = {name: self.declare_parameter(name, default).value
             for name, default in DEFAULTS.items()}
        self.sim = HapticSimulator(p["world_file"] or None, seed=int(p["seed"]))
        dt = self.sim.timestep
        self.steps_per_cycle = _ratio(1.0 / float(p["state_rate"]), dt, "state_rate period")
        tactile_steps = _ratio(1.0 / float(p["tactile_rate"]), dt, "tactile_rate period")
        self.tactile_every = _ratio(tactile_steps, self.steps_per_cycle, "tactile/state rates")
        self.lockstep = bool(p["lockstep"])
        self.lockstep_lag = int(p["lockstep_lag"])
        if self.lockstep_lag not in (0, 1):
            raise ValueError(f"lockstep_lag must be 0 or 1, got {p['lockstep_lag']}")
        self._stepped_stamp = -math.inf  # stamp of the last command that made a step
        self._ahead = 0  # steps still granted without a new command (lockstep_lag)
        self._primed = False  # the lag's step ahead was granted
        self.republish_period = float(p["lockstep_republish_period"])
        self.pacer = Pacer(float(p["real_time_factor"]))
        self.frames = {k: str(p[k]) for k in ("world_frame", "ft_frame", "tactile_frame")}
        self.description = str(self.sim.config.description_file())
        self.rejected_commands = 0
        robot = self.sim.config.robot_config
        self.guard = CommandGuard.for_robot(Kinematics(self.sim.model), robot)
        self.command_timeout = self.guard.timeout

        # (work, its future for a service, the command's stamp (s) or None)
        self._actions: queue.SimpleQueue[tuple[Callable[[], Any], Future | None,
                                               float | None]] = queue.SimpleQueue()
        sensor_qos = qos_profile_sensor_data
        self.pub_clock = self.create_publisher(
            Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_joints = self.create_publisher(JointState, "joint_states", sensor_qos)
        self.pub_wrench = self.create_publisher(WrenchStamped, "ft_sensor/wrench", sensor_qos)
        self.pub_tactile = self.create_publisher(Image, "tactile/image", sensor_qos)
        self.pub_scene = self.create_publisher(
            TFMessage, "/tf_static", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_subscription(JointImpedanceCommand, "joint_impedance_command",
                                 self._on_command, 10)
        self.create_service(PlaceObject, "sim/place_object", self._on_place)
        self.create_service(ResetSim, "sim/reset", self._on_reset)
        self.create_service(GetSimInfo, "sim/info", self._on_info)
        self.create_service(GetDriverInfo, "driver/info", self._on_driver_info)
        self._rates = (float(p["state_rate"]), float(p["tactile_rate"]))
        self._joint_msg = JointState(name=list(self.sim.joint_names))
        self._clock_msg = Clock()
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = self.frames["ft_frame"]
        self._image_msg = image_to_msg(self.sim.tactile_image(), self.frames["tactile_frame"], 0.0)
        self.get_logger().info(
            f"world {self.description}: {len(self.sim.config.objects)} objects, zones "
            f"{sorted(self.sim.config.zones)}; dt {dt * 1e3:g} ms, state every "
            f"{self.steps_per_cycle} steps, tactile every {self.tactile_every} cycles, "
            f"rtf {self.pacer.rtf or 'max'}, lockstep {self.lockstep}"
        )

    # ------------------------------------------------------------------ executor thread side
    def _submit(self, fn: Callable[[], Any], wait: bool) -> Any:
        fut: Future | None = Future() if wait else None
        self._actions.put((fn, fut, None))
        return fut.result(timeout=SERVICE_TIMEOUT_S) if fut else None

    def _on_command(self, msg: JointImpedanceCommand) -> None:
        st = msg.header.stamp
        self._actions.put((lambda: self._apply_command(msg), None, st.sec + st.nanosec * 1e-9))

    def _on_place(self, req: PlaceObject.Request, res: PlaceObject.Response):
        def place() -> str:
            self.sim.place_object(req.object or None, req.zone, req.dx, req.dy, req.dyaw)
            self.publish_scene()
            what = req.object or "nothing"
            return f"placed {what} in {req.zone} (dx={req.dx:g}, dy={req.dy:g}, dyaw={req.dyaw:g})"

        return self._answer(place, res)

    def _on_reset(self, req: ResetSim.Request, res: ResetSim.Response):
        def reset() -> str:
            if req.clear_objects:
                for zone in list(self.sim.placements()):
                    self.sim.place_object(None, zone)
            self.sim.reset()
            self.guard.reset()
            self._stepped_stamp, self._ahead, self._primed = -math.inf, 0, False
            self.publish_scene()
            return "reset to home" + (", objects cleared" if req.clear_objects else "")

        return self._answer(reset, res)

    def _answer(self, fn: Callable[[], str], res):
        try:
            res.message = self._submit(fn, wait=True)
            res.success = True
        except ValueError as exc:
            res.success, res.message = False, str(exc)
        except TimeoutError:
            res.success, res.message = False, "simulator loop did not answer in time"
        if res.success:
            self.get_logger().info(res.message)
        else:
            self.get_logger().warning(res.message)
        return res

    def _on_info(self, _req: GetSimInfo.Request, res: GetSimInfo.Response):
        def info() -> GetSimInfo.Response:
            cfg, placed = self.sim.config, self.sim.placements()
            res.objects = sorted(cfg.objects)
            res.zones = sorted(cfg.zones)
            for name in res.zones:
                zone = cfg.zones[name]
                frame = PoseStamped()
                frame.header.frame_id = self.frames["world_frame"]
                frame.pose = pose_to_msg(
                    zone.origin, (math.cos(zone.yaw / 2), 0.0, 0.0, math.sin(zone.yaw / 2)))
                res.zone_frames.append(frame)
                res.zone_half_widths.append(float(zone.half_width))
                res.placed.append(placed.get(name, {}).get("object", ""))
            res.joint_names = list(self.sim.joint_names)
            res.timestep = self.sim.timestep
            res.real_time_factor = self.pacer.rtf
            res.lockstep = self.lockstep
            res.description = self.description
            return res

        return self._submit(info, wait=True)

    def _on_driver_info(self, _req, res: GetDriverInfo.Response) -> GetDriverInfo.Response:
        res.driver, res.mode = self.get_name(), "sim"
        self.guard.describe(res)
        res.command_timeout = self.command_timeout
        res.state_rate, res.tactile_rate = self._rates
        res.lockstep, res.rejected_commands = self.lockstep, self.rejected_commands
        return res

    # ------------------------------------------------------------------ physics thread side
    def _apply_command(self, msg: JointImpedanceCommand) -> bool:
        """Apply a command in the physics thread; a bad one is refused (CommandGuard: never
        clamped) and the last one held."""
        try:
            if self.lockstep:
                check_command_stamp(to_seconds(msg.header.stamp), self.sim.time)
            ok = self.guard.check(msg.name, msg.position, msg.stiffness, msg.damping, msg.torque,
                                  measured=self.sim.joint_state()[0], now=time.monotonic())
        except ValueError as exc:
            self.rejected_commands += 1
            self.get_logger().error(f"rejected joint command (holding the last one): {exc}",
                                    throttle_duration_sec=1.0)
            return False
        self.sim.set_command(ok.q, ok.stiffness, ok.damping)
        return True

    def _hold_if_stale(self) -> None:
        """No command for command_timeout s (wall: the commands come from a wall-clocked
        stream, and a sim running faster than real time must not call them stale): hold the
        measured position. Lockstep never gets here (it waits for commands)."""
        if self.guard.stale(time.monotonic()):
            self.sim.set_command(self.sim.joint_state()[0])
            self.get_logger().warning(f"no joint command for {self.command_timeout:g} s: "
                                      "holding the measured position")

    def _run_action(self, fn: Callable[[], Any], fut: Future | None) -> Any:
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

    def publish_state(self, with_tactile: bool) -> None:
        """Publish the sensor state; messages are reused (construction dominated the cost)."""
        sim, t = self.sim, self.sim.time
        ts = stamp(t)
        self._clock_msg.clock = ts
        self.pub_clock.publish(self._clock_msg)
        q, qd, tau = sim.joint_state()
        js = self._joint_msg
        js.header.stamp = ts
        js.position, js.velocity, js.effort = q.tolist(), qd.tolist(), tau.tolist()
        self.pub_joints.publish(js)
        force, torque = sim.wrench()
        w = self._wrench_msg
        w.header.stamp = ts
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = force.tolist()
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = torque.tolist()
        self.pub_wrench.publish(w)
        if with_tactile:
            img = self._image_msg
            img.header.stamp = ts
            img.data = sim.tactile_image().tobytes()
            self.pub_tactile.publish(img)

    def publish_scene(self) -> None:
        """/tf_static: the table and every object body as they stand now (physics thread)."""
        msg, ts = TFMessage(), stamp(self.sim.time)
        model, data = self.sim.model, self.sim.data
        for child, body in [("table", "table")] + [(f"object/{o}", o) for o in
                                                   sorted(self.sim.config.objects)]:
            b = model.body(body).id
            t = TransformStamped(child_frame_id=child)
            t.header.stamp, t.header.frame_id = ts, self.frames["world_frame"]
            tr, rot = t.transform.translation, t.transform.rotation
            tr.x, tr.y, tr.z = data.xpos[b].tolist()
            rot.w, rot.x, rot.y, rot.z = data.xquat[b].tolist()
            msg.transforms.append(t)
        self.pub_scene.publish(msg)

    def _lockstep_command(self) -> bool:
        """Wait for the next queued work; True when it was a command that makes a step (see
        the module docstring), False for a service call, a command (good or refused) for a
        state already answered, or nothing for lockstep_republish_period (then the held state
        is published again, same stamps)."""
        try:
            fn, fut, stamp = self._actions.get(timeout=self.republish_period)
        except queue.Empty:
            self.publish_state(with_tactile=True)
            return False
        self._run_action(fn, fut)
        if fut is not None:
            return False
        # A refused command still answers its state: the driver holds the last good command
        # and time goes on (a frozen clock would stall the whole graph on one bad command).
        # a stamped command answers the state of its stamp (a later stamp answers none:
        # refused in _apply_command, never recorded)
        if stamp and stamp <= self.sim.time + STAMP_TOLERANCE:
            if stamp <= self._stepped_stamp + 1e-9:
                return False
            self._stepped_stamp = stamp
        if not self._primed:
            self._ahead, self._primed = self.lockstep_lag, True
        return True

    def run(self) -> None:
        """The physics loop (main thread) until rclpy shuts down."""
        cycle = 0
        self.publish_scene()
        self.publish_state(with_tactile=True)
        while rclpy.ok():
            if self.lockstep:
                if self._ahead > 0:  # lockstep_lag: a step on the command in force
                    self._ahead -= 1
                elif not self._lockstep_command():
                    continue
            else:
                while True:
                    try:
                        self._run_action(*self._actions.get_nowait()[:2])
                    except queue.Empty:
                        break
                self._hold_if_stale()
            self.sim.step(self.steps_per_cycle)
            cycle += 1
            self.publish_state(with_tactile=cycle % self.tactile_every == 0)
            self.pacer.wait(self.sim.time)


def _ratio(a: float, b: float, what: str) -> int:
    """a / b as a positive integer, or a ValueError naming the parameters."""
    n = round(a / b)
    if n < 1 or abs(n * b - a) > 1e-6 * max(a, b):
        raise ValueError(f"{what}: {a:g} is not a positive integer multiple of {b:g}")
    return int(n)


def main(args: list[str] | None = None) -> int:
    if not init("sim_node", args):  # a missing or malformed params file
        return 2
    node = build(SimNode, "sim_node", args)  # a bad parameter, or an unknown one in a file
    if node is None:
        return 2
    executor = events_executor(node)
    spinner = threading.Thread(target=_spin, args=(executor,), name="ros-executor")
    spinner.start()
    try:
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():  # a publish racing the SIGINT/SIGTERM shutdown is a clean stop
            raise
    finally:
        rclpy.try_shutdown()  # wakes the executor thread; join it before tearing down
        spinner.join(timeout=5.0)
        executor.shutdown()
        node.destroy_node()
    return 1 if _spin_failed else 0


def _spin(executor: Executor) -> None:
    """Spin until shutdown; a crashing callback takes the whole node down, never half of it."""
    global _spin_failed
    try:
        spin_events(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        _spin_failed = True
        traceback.print_exc()
        rclpy.try_shutdown()


_spin_failed = False


if __name__ == "__main__":
    sys.exit(main())
