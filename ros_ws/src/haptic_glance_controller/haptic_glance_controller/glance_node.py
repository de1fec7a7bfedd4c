"""`glance_controller`: the haptic-glance service (paper Fig. 3) over the Cartesian controller.

`execute_glance(zone, x, phi)` runs To Pos -> Go Down -> Go Up by sending CartesianTargets and
watching tactile/image, ft_sensor/wrench, controller/state and contact_events; the decisions
are plain Python in glance_machine.py.

Threads: the sensor subscriptions live on a helper node (`<name>_io`) spun by its own
single-threaded executor, and each tactile image is one tick of the machine, on its stamp (sim
time). The service blocks until the machine finishes; it runs on a small multi-threaded
executor (services and a 10 Hz watchdog only, never the high-rate topics) so that a second
request gets BUSY meanwhile. (An `async` service awaiting a Future starves every subscription of
rclpy 7.1's single-threaded executor: measured, 0 messages delivered while it waits.) The
wall-clock watchdog ends a glance with ERROR if the sensors fall silent (a dead driver also
freezes sim time).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, WrenchStamped
from haptic_msgs.msg import CartesianTarget, ContactEvent, ControllerState, GlanceState
from haptic_msgs.srv import ExecuteGlance
from haptic_sim.messages import msg_to_image, pose_to_msg, stamp, to_seconds
from haptic_sim.spinning import spin_with_helper
from haptic_sim.world import WorldConfig
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from .glance_machine import (
    DEFAULTS,
    GlanceMachine,
    GlanceParams,
    GlanceRequestError,
    Outcome,
    Phase,
)


@dataclass
class _Deviation:
    """A controller stop event as the machine expects it (value, threshold, kind)."""

    value: float
    threshold: float
    kind: str = "deviation"  # deviation [m] | high_force [N]


def _duration(seconds: float) -> Duration:
    ns = max(0, round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class GlanceControllerNode(Node):
    """Thin ROS shell around GlanceMachine."""

    def __init__(self) -> None:
        super().__init__("glance_controller")
        params = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        world_file = self.declare_parameter("world_file", "").value
        self.world_frame = self.declare_parameter("world_frame", "world").value
        self.watchdog = float(self.declare_parameter("sensor_watchdog_timeout", 1.0).value)
        zones = WorldConfig.load(world_file or None).zones
        self.machine = GlanceMachine(GlanceParams.from_dict(params), zones)
        self._ctrl_state = ControllerState.IDLE
        self._ctrl_msg: ControllerState | None = None
        self._pose: PoseStamped | None = None  # measured tool pose, every control cycle
        self._wrench: WrenchStamped | None = None
        self._deviation: _Deviation | None = None
        self._last_rx: float | None = None
        self._now = 0.0
        self._captured: tuple[Image | None, WrenchStamped | None, PoseStamped | None] | None \
            = None

        self._lock = threading.Lock()  # machine and latest readings: io thread vs service
        self._in_service = False  # a request is being served (maybe still waiting to start)
        self._finished = threading.Event()
        self._result = None
        self._request = ("", 0.0, 0.0)
        self._sent: list[float] | None = None  # position of the last target sent (world)

        self.pub_target = self.create_publisher(CartesianTarget, "target", 10)
        self.pub_state = self.create_publisher(GlanceState, "glance/state", 10)
        self.pub_event = self.create_publisher(ContactEvent, "contact_events", 10)
        # Not subject to the command line's remaps (`__node:=` would rename it to our name).
        self.io = Node(f"{self.get_name()}_io", context=self.context, use_global_arguments=False)
        io = self.io
        io.create_subscription(Image, "tactile/image", self._on_tactile, qos_profile_sensor_data)
        io.create_subscription(WrenchStamped, "ft_sensor/wrench",
                               lambda m: setattr(self, "_wrench", m), qos_profile_sensor_data)
        io.create_subscription(ControllerState, "controller/state", self._on_ctrl_state, 10)
        io.create_subscription(PoseStamped, "current_pose",
                               lambda m: setattr(self, "_pose", m), qos_profile_sensor_data)
        io.create_subscription(ContactEvent, "contact_events", self._on_event, 10)
        self.stop_client = io.create_client(Trigger, "controller/stop")
        group = ReentrantCallbackGroup()
        self.create_service(ExecuteGlance, "execute_glance", self._on_execute,
                            callback_group=group)
        self.create_timer(0.1, self._on_watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME),
                          callback_group=group)
        self.get_logger().info(f"execute_glance ready for zones {sorted(zones)}")

    # ------------------------------------------------------------------ inputs
    def _on_ctrl_state(self, msg: ControllerState) -> None:
        self._ctrl_state, self._ctrl_msg = msg.state, msg

    def _on_event(self, msg: ContactEvent) -> None:
        if msg.source == self.get_name():
            return
        if msg.type == ContactEvent.DEVIATION:
            self._deviation = _Deviation(msg.value, msg.threshold)
        elif msg.type == ContactEvent.HIGH_FORCE:
            self._deviation = _Deviation(msg.value, msg.threshold, "high_force")

    def _on_tactile(self, msg: Image) -> None:
        t = to_seconds(msg.header.stamp)
        if t < self._now:  # the driver restarted: its old readings mean nothing now
            with self._lock:
                self._wrench, self._ctrl_msg, self._pose = None, None, None
                self._ctrl_state = ControllerState.IDLE
                if self.machine.busy:
                    self._act(self.machine.abort(self._now, Outcome.ERROR,
                                                 "driver restarted during the glance"))
        self._last_rx = time.monotonic()
        self._now = t
        with self._lock:
            if not self.machine.busy:
                return
            img = msg_to_image(msg)
            w = self._wrench.wrench.force if self._wrench is not None else None
            force = np.array([w.x, w.y, w.z]) if w is not None else None
            event = self._deviation
            if (event is not None and event.kind == "high_force"
                    and self.machine.phase != Phase.GO_DOWN):
                event = None  # the controller's late report of the stop that ended Go Down
            action = self.machine.on_tick(self._now, self._acknowledged_state(),
                                          float(img.max()), force, event)
            self._deviation = None
            if action.capture:
                self._captured = (msg, self._wrench, self._pose)
            elif any(tr.state == Phase.GO_UP for tr in action.transitions):
                # a failed Go Down (force, deviation, ...): the pose and wrench of the stop
                self._captured = (None, self._wrench, self._pose)
            self._act(action)

    def _acknowledged_state(self) -> int:
        """The controller's state, but REACHED/STOPPED only once it reports our last target.

        controller/state arrives on its own topic, a few lockstep cycles behind; a REACHED or
        STOPPED of the previous motion (a zero-length move reaches at once and may never show
        MOVING) must not end the phase that just sent a new target.
        """
        state, msg = self._ctrl_state, self._ctrl_msg
        if state in (ControllerState.REACHED, ControllerState.STOPPED) and self._sent is not None:
            if msg is None:
                return ControllerState.MOVING
            tp = msg.target_pose.position
            if max(abs(tp.x - self._sent[0]), abs(tp.y - self._sent[1]),
                   abs(tp.z - self._sent[2])) > 1e-6:
                return ControllerState.MOVING
        return state

    def _on_watchdog(self) -> None:
        with self._lock:
            if self.machine.busy and (self._last_rx is None
                                      or time.monotonic() - self._last_rx > self.watchdog):
                self.get_logger().error(f"no tactile data for {self.watchdog:g} s: aborting")
                self._act(self.machine.abort(self._now, Outcome.ERROR,
                                             f"sensor data lost for {self.watchdog:g} s "
                                             "(driver or simulator down?)"))

    # ------------------------------------------------------------------ outputs
    def _send(self, req) -> None:
        t = CartesianTarget(
            max_linear_velocity=float(req.limits.max_linear_velocity),
            max_linear_acceleration=float(req.limits.max_linear_acceleration),
            max_angular_velocity=float(req.limits.max_angular_velocity),
            max_angular_acceleration=float(req.limits.max_angular_acceleration),
            joint_stiffness=[float(v) for v in req.stiffness],
            joint_damping=[float(v) for v in req.damping],
            deviation_threshold=float(req.deviation_threshold),
            max_contact_force=float(req.max_contact_force))
        t.pose.header.frame_id = self.world_frame
        t.pose.pose = pose_to_msg(req.pos, req.quat)
        self._sent = [float(v) for v in req.pos]
        self.pub_target.publish(t)

    def _act(self, action) -> None:
        if action.motion is not None:
            self._send(action.motion)
        if action.stop and self.stop_client.service_is_ready():
            self.stop_client.call_async(Trigger.Request())
        for tr in action.transitions:
            m = self.machine
            msg = GlanceState(glance_id=tr.glance_id, state=int(tr.state),
                              previous_state=int(tr.previous), message=tr.message,
                              outcome=255 if tr.outcome is None else int(tr.outcome))
            if m.result is not None or m.busy:
                msg.zone, msg.x, msg.phi = self._request
            msg.header.stamp = self._stamp(tr.time)
            self.pub_state.publish(msg)
        if action.result is not None:
            self._result = action.result
            self._finished.set()

    @staticmethod
    def _stamp(t: float):
        return stamp(max(t, 0.0))

    # ------------------------------------------------------------------ the service
    def _on_execute(self, req: ExecuteGlance.Request,
                    res: ExecuteGlance.Response) -> ExecuteGlance.Response:
        """One request at a time: a second one, also while the first still waits for the
        driver/controller to be ready, gets BUSY (INVALID if it is invalid anyway)."""
        with self._lock:
            if self._in_service:
                why = self.machine.validate(req.zone, req.x, req.phi)
                r = ExecuteGlance.Response
                res.outcome = r.INVALID if why else r.BUSY
                res.message = why or "busy: a glance is already running"
                return res
            self._in_service = True
        try:
            return self._execute(req, res)
        finally:
            with self._lock:
                self._in_service = False

    def _execute(self, req: ExecuteGlance.Request,
                 res: ExecuteGlance.Response) -> ExecuteGlance.Response:
        wall0 = time.monotonic()
        # A driver or controller that just (re)started may still be in discovery: give it a
        # moment (a target published before the controller matched would be lost, and a
        # lockstep sim would then wait forever for commands).
        # The controller publishes current_pose only once it has joint states: a target sent
        # before that is rejected, and a lockstep sim then never advances.
        def ready() -> bool:
            fresh = self._last_rx is not None and time.monotonic() - self._last_rx < self.watchdog
            return (fresh and self.pub_target.get_subscription_count() > 0
                    and self._pose is not None)

        while not ready() and time.monotonic() - wall0 < 2 * self.watchdog:
            time.sleep(0.02)
        if self.pub_target.get_subscription_count() == 0 and self.machine.validate(
                req.zone, req.x, req.phi) is None and not self.machine.busy:
            res.outcome = ExecuteGlance.Response.ERROR
            res.message = "no Cartesian controller subscribes to 'target': is it running?"
            return res
        if self._pose is None and self.machine.validate(
                req.zone, req.x, req.phi) is None and not self.machine.busy:
            res.outcome = ExecuteGlance.Response.ERROR
            res.message = ("the Cartesian controller reports no pose: does it receive "
                           "joint_states?")
            return res
        with self._lock:
            fresh = self._last_rx is not None and time.monotonic() - self._last_rx < self.watchdog
            if not fresh and not self.machine.busy and self.machine.validate(
                    req.zone, req.x, req.phi) is None:
                res.outcome = ExecuteGlance.Response.ERROR
                res.message = "no tactile data: is the driver / simulator running?"
                return res
            try:
                first = self.machine.start(req.zone, req.x, req.phi, self._now)
            except GlanceRequestError as exc:
                res.outcome, res.message = int(exc.outcome), str(exc)
                self.get_logger().warning(f"glance refused: {exc}")
                return res
            self._request = (req.zone, float(req.x), float(req.phi))
            self._captured, self._deviation, self._result = None, None, None
            self._finished.clear()
            self._send(first)
        p = self.machine.params
        limit = p.to_pos_timeout + p.go_down_timeout + p.go_up_timeout + 10 * self.watchdog
        if not self._finished.wait(timeout=limit):  # sim time may crawl; never hang forever
            with self._lock:
                self._act(self.machine.abort(self._now, Outcome.TIMEOUT,
                                             f"no result after {limit:g} s wall"))
        with self._lock:
            result = self._result
            self._fill(res, result, time.monotonic() - wall0)
        self.get_logger().info(
            f"glance {result.glance_id} {req.zone} x={req.x:+.2f} phi={req.phi:+.3f}: "
            f"{Outcome(result.outcome).name} peak {result.peak_force:.1f} N "
            f"({result.total_duration:.2f} s sim, {res.wall_time:.2f} s wall)")
        return res

    def _fill(self, res: ExecuteGlance.Response, r, wall: float) -> None:
        res.outcome, res.message, res.glance_id = int(r.outcome), r.message, r.glance_id
        res.peak_force = float(r.peak_force)
        res.to_pos_duration = _duration(r.to_pos_duration)
        res.go_down_duration = _duration(r.go_down_duration)
        res.go_up_duration = _duration(r.go_up_duration)
        res.wall_time = wall
        if self._captured is not None:
            image, wrench, pose = self._captured
            if r.outcome == Outcome.SUCCESS and image is not None:
                res.pressure = image
            if wrench is not None:
                res.wrench = wrench
            if pose is not None:
                res.sensor_pose = pose
        if r.outcome != Outcome.SUCCESS and math.isfinite(r.event_force):
            kind = {Outcome.HIGH_FORCE: ContactEvent.HIGH_FORCE,
                    Outcome.DEVIATION: ContactEvent.DEVIATION}.get(Outcome(r.outcome))
            if kind is not None:
                self._publish_event(kind, r.event_force, self.machine.params.max_force)
        elif r.outcome == Outcome.SUCCESS:
            self._publish_event(ContactEvent.TACTILE, r.event_tactile_max,
                                self.machine.params.pressure_threshold)

    def _publish_event(self, kind: int, value: float, threshold: float) -> None:
        msg = ContactEvent(type=kind, source=self.get_name(), value=float(value),
                           threshold=float(threshold))
        msg.header.stamp = self._stamp(self._now)
        msg.header.frame_id = self.world_frame
        if self._captured is not None:
            _, wrench, pose = self._captured
            if wrench is not None:
                msg.wrench = wrench.wrench
            if pose is not None:
                msg.sensor_pose = pose.pose
        self.pub_event.publish(msg)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = GlanceControllerNode()
    spin_with_helper(node, node.io, "sensors")
    return 0


if __name__ == "__main__":
    sys.exit(main())
