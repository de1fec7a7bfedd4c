"""`glance_controller`: the haptic-glance action (paper Fig. 3) over the Cartesian controller.

The `execute_glance` action (haptic_msgs/action/ExecuteGlance) runs To Pos -> Go Down -> Go Up
by sending CartesianTargets and watching tactile/image, ft_sensor/wrench, controller/state,
current_pose and contact_events; feedback (phase, tactile max, contact force) at 10 Hz wall;
a cancel sends the arm back up and ends the goal CANCELED. The decisions, including which
controller reports count (acknowledgement, late events), are plain Python in glance_machine.py.

Threads: the sensor subscriptions live on a helper node (`<name>_io`, with the process's
remaps: haptic_common.spinning.helper_node) spun by its own single-threaded executor, and
each tactile image is one tick of the machine, on its stamp (sim time). The action's execute
callback blocks until the machine finishes; it runs on a small multi-threaded executor (the
action server and a 10 Hz watchdog only, never the high-rate topics) so that a second goal gets
BUSY meanwhile. The wall-clock watchdog ends a glance with ERROR if the sensors fall silent (a
dead driver also freezes sim time).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from haptic_common.messages import msg_to_image, pose_to_msg, stamp, to_seconds
from haptic_common.spinning import helper_node, spin_with_helper
from haptic_common.zones import ZoneConfig
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import CartesianTarget, ContactEvent, ControllerState, GlanceState
from rclpy.action import ActionServer, CancelResponse, GoalResponse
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


def _at(history, t) -> object | None:
    """The message of `history` whose stamp is closest to `t` (None if empty)."""
    want = to_seconds(t)
    snapshot = list(history)  # one C-level copy: the io thread keeps appending
    return min(snapshot, key=lambda m: abs(to_seconds(m.header.stamp) - want), default=None)


def _duration(seconds: float) -> Duration:
    ns = max(0, round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


HISTORY = 1024  # messages of pose / wrench kept: 8 s at 125 Hz, more than a Go Up


class GlanceControllerNode(Node):
    """Thin ROS shell around GlanceMachine."""

    def __init__(self) -> None:
        super().__init__("glance_controller")
        params = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        zones_file = self.declare_parameter("zones_file", "").value
        self.world_frame = self.declare_parameter("world_frame", "world").value
        self.watchdog = float(self.declare_parameter("sensor_watchdog_timeout", 1.0).value)
        zones = ZoneConfig.load(zones_file or None).zones
        self.machine = GlanceMachine(GlanceParams.from_dict(params), zones)
        self._ctrl_state = ControllerState.IDLE
        self._ctrl_msg: ControllerState | None = None
        self._pose: PoseStamped | None = None  # measured tool pose, every control cycle
        self._wrench: WrenchStamped | None = None
        # The last seconds of both, so the event sample takes the pose and wrench of the
        # tactile image's own stamp (under load the pose topic can lag the image by 100+ ms).
        self._poses: deque[PoseStamped] = deque(maxlen=HISTORY)
        self._wrenches: deque[WrenchStamped] = deque(maxlen=HISTORY)
        self._deviation: _Deviation | None = None
        self._last_rx: float | None = None
        self._now = 0.0
        self._captured: tuple[Image | None, Time] | None \
            = None

        self._lock = threading.Lock()  # machine and latest readings: io thread vs service
        self._in_service = False  # a request is being served (maybe still waiting to start)
        self._finished = threading.Event()
        self._result = None
        self._request = ("", 0.0, 0.0)
        self._tactile_max = 0.0

        self.pub_target = self.create_publisher(CartesianTarget, "target", 10)
        self.pub_state = self.create_publisher(GlanceState, "glance/state", 10)
        self.pub_event = self.create_publisher(ContactEvent, "contact_events", 10)
        self.io = helper_node(self, "io")
        io = self.io
        subs = {
            "tactile": io.create_subscription(Image, "tactile/image", self._on_tactile,
                                              qos_profile_sensor_data),
            "wrench": io.create_subscription(WrenchStamped, "ft_sensor/wrench", self._on_wrench,
                                             qos_profile_sensor_data),
            "state": io.create_subscription(ControllerState, "controller/state",
                                            self._on_ctrl_state, 10),
            "pose": io.create_subscription(PoseStamped, "current_pose", self._on_pose,
                                           qos_profile_sensor_data),
            "events": io.create_subscription(ContactEvent, "contact_events", self._on_event, 10),
        }
        self._topics = {k: sub.topic_name for k, sub in subs.items()}
        self.stop_client = io.create_client(Trigger, "controller/stop")
        group = ReentrantCallbackGroup()
        self._server = ActionServer(self, ExecuteGlance, "execute_glance", self._on_execute,
                                    goal_callback=lambda _g: GoalResponse.ACCEPT,
                                    cancel_callback=lambda _h: CancelResponse.ACCEPT,
                                    callback_group=group)
        self.create_timer(0.1, self._on_watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME),
                          callback_group=group)
        self.get_logger().info(f"execute_glance ready for zones {sorted(zones)}; "
                               f"inputs {self._topics}")

    # ------------------------------------------------------------------ inputs
    def _on_wrench(self, msg: WrenchStamped) -> None:
        self._wrench = msg
        self._wrenches.append(msg)

    def _on_pose(self, msg: PoseStamped) -> None:
        self._pose = msg
        self._poses.append(msg)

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
                self._poses.clear()
                self._wrenches.clear()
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
            tp = self._ctrl_msg.target_pose.position if self._ctrl_msg is not None else None
            self._tactile_max = float(img.max())
            action = self.machine.on_tick(self._now, self._ctrl_state, self._tactile_max, force,
                                          self._deviation,
                                          None if tp is None else (tp.x, tp.y, tp.z))
            self._deviation = None
            if action.capture:
                self._captured = (msg, msg.header.stamp)
            elif any(tr.state == Phase.GO_UP for tr in action.transitions):
                # a failed Go Down (force, deviation, ...): the pose and wrench of the stop
                self._captured = (None, msg.header.stamp)
            self._act(action)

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

    # ------------------------------------------------------------------ the action
    def _on_execute(self, goal_handle) -> ExecuteGlance.Result:
        """One goal at a time: a second one, also while the first still waits for the
        driver/controller to be ready, ends BUSY (INVALID if it is invalid anyway)."""
        req, res = goal_handle.request, ExecuteGlance.Result()
        with self._lock:
            busy = self._in_service
            self._in_service = True
        if busy:
            why = self.machine.validate(req.zone, req.x, req.phi)
            res.outcome = Outcome.INVALID if why else Outcome.BUSY
            res.message = why or "busy: a glance is already running"
            goal_handle.abort()
            return res
        try:
            self._execute(goal_handle, req, res)
        finally:
            with self._lock:
                self._in_service = False
        if res.outcome == Outcome.CANCELED:
            goal_handle.canceled()
        elif res.outcome in (Outcome.INVALID, Outcome.BUSY, Outcome.ERROR):
            goal_handle.abort()
        else:
            goal_handle.succeed()
        return res

    def _refuse(self, req, res, outcome: Outcome, message: str) -> None:
        res.outcome, res.message = int(outcome), message
        self.get_logger().warning(f"glance {req.zone} x={req.x:+.2f} phi={req.phi:+.3f} "
                                  f"refused: {message}")

    def _missing_input(self) -> str | None:
        """What the glance would lack right now (the driver's or controller's data), or None."""
        if self._last_rx is None or time.monotonic() - self._last_rx >= self.watchdog:
            return (f"no data on '{self._topics['tactile']}': is the driver / simulator "
                    "running, and are its topics remapped to this name?")
        if self._wrench is None:
            return f"no data on '{self._topics['wrench']}' (F/T sensor)"
        if self.pub_target.get_subscription_count() == 0:
            return (f"no Cartesian controller subscribes to '{self.pub_target.topic_name}': "
                    "is it running?")
        if self._pose is None:
            return (f"no data on '{self._topics['pose']}': the Cartesian controller publishes it "
                    "once it receives joint states: does it?")
        return None

    def _execute(self, goal_handle, req, res) -> None:
        wall0 = time.monotonic()
        why = self.machine.validate(req.zone, req.x, req.phi)
        if why is not None:
            return self._refuse(req, res, Outcome.INVALID, why)
        # A driver or controller that just (re)started may still be in discovery: give it a
        # moment (a target published before the controller matched would be lost, and a
        # lockstep sim would then wait forever for commands; a target before the controller
        # has joint states is rejected, and a lockstep sim then never advances).
        while self._missing_input() is not None and time.monotonic() - wall0 < 2 * self.watchdog:
            time.sleep(0.02)
        with self._lock:
            missing = self._missing_input()
            if missing is not None:
                return self._refuse(req, res, Outcome.ERROR, missing)
            try:
                first = self.machine.start(req.zone, req.x, req.phi, self._now)
            except GlanceRequestError as exc:
                return self._refuse(req, res, exc.outcome, str(exc))
            self._request = (req.zone, float(req.x), float(req.phi))
            self._captured, self._deviation, self._result = None, None, None
            self._finished.clear()
            self._send(first)
        p = self.machine.params
        limit = p.to_pos_timeout + p.go_down_timeout + p.go_up_timeout + 10 * self.watchdog
        cancelled = False
        while not self._finished.wait(timeout=0.1):
            with self._lock:
                if time.monotonic() - wall0 > limit:  # sim time may crawl; never hang forever
                    self._act(self.machine.abort(self._now, Outcome.TIMEOUT,
                                                 f"no result after {limit:g} s wall"))
                    break
                if goal_handle.is_cancel_requested and not cancelled:
                    cancelled = True
                    self._act(self.machine.cancel(self._now))
                feedback = self._feedback()
            goal_handle.publish_feedback(feedback)
        with self._lock:
            result = self._result
            self._fill(res, result, time.monotonic() - wall0)
        self.get_logger().info(
            f"glance {result.glance_id} {req.zone} x={req.x:+.2f} phi={req.phi:+.3f}: "
            f"{Outcome(result.outcome).name} peak {result.peak_force:.1f} N "
            f"({result.total_duration:.2f} s sim, {res.wall_time:.2f} s wall)")
        return None

    def _feedback(self) -> ExecuteGlance.Feedback:
        m = self.machine
        fb = ExecuteGlance.Feedback(phase=int(m.phase), phase_name=m.phase.name,
                                    glance_id=m.glance_id, tactile_max=self._tactile_max,
                                    contact_force=float(m.contact_force))
        fb.stamp = self._stamp(self._now)
        return fb

    def _fill(self, res: ExecuteGlance.Result, r, wall: float) -> None:
        res.outcome, res.message, res.glance_id = int(r.outcome), r.message, r.glance_id
        res.peak_force = float(r.peak_force)
        res.to_pos_duration = _duration(r.to_pos_duration)
        res.go_down_duration = _duration(r.go_down_duration)
        res.go_up_duration = _duration(r.go_up_duration)
        res.wall_time = wall
        if self._captured is not None:
            image, wrench, pose = self._event_sample()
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

    def _event_sample(self) -> tuple[Image | None, WrenchStamped | None, PoseStamped | None]:
        """The event's image and the wrench and pose stamped closest to it (by the end of the
        glance the controller's pose of that cycle has long arrived)."""
        image, t = self._captured
        return image, _at(self._wrenches, t), _at(self._poses, t)

    def _publish_event(self, kind: int, value: float, threshold: float) -> None:
        msg = ContactEvent(type=kind, source=self.get_name(), value=float(value),
                           threshold=float(threshold))
        msg.header.stamp = self._stamp(self._now)
        msg.header.frame_id = self.world_frame
        if self._captured is not None:
            _, wrench, pose = self._event_sample()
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
