"""`glance_controller`: the haptic-glance action (paper Fig. 3) over the Cartesian controller.

The `execute_glance` action (haptic_msgs/action/ExecuteGlance) runs To Pos -> Go Down -> Go Up
by sending CartesianTargets and watching tactile/image, ft_sensor/wrench, controller/state,
current_pose and contact_events; feedback (phase, tactile max, contact force) at 10 Hz wall;
a cancel sends the arm back up and ends the goal CANCELED. The decisions are plain Python:
glance_machine.py (the glance) and glance_supervisor.py (driver restarts, the watchdogs, missing
inputs, the event sample); this node turns messages into their inputs and their actions into
messages.

Threads: the sensor subscriptions live on a helper node (`<name>_io`, with the process's
remaps: haptic_common.spinning.helper_node) spun by its own single-threaded executor. The
action's execute callback blocks until the machine finishes; it runs on a small multi-threaded
executor (the action server and a 10 Hz watchdog only, never the high-rate topics) so that a
second goal gets BUSY meanwhile. Every goal gets feedback at 10 Hz wall, also while it waits
for its inputs, so a client can tell a lost glance controller from a slow glance.
"""

from __future__ import annotations

import sys
import threading
import time

import rclpy
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, WrenchStamped
from haptic_common.messages import msg_to_image, pose_to_msg, stamp, to_seconds
from haptic_common.spinning import helper_node, log_at, spin_with_helper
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

from .glance_machine import DEFAULTS, GlanceMachine, GlanceParams, GlanceRequestError, Outcome
from .glance_supervisor import ControllerReport, Deviation, GlanceSupervisor

FEEDBACK_PERIOD = 0.1  # s wall: feedback, also while a goal waits for its inputs
EVENT_KINDS = {"tactile": ContactEvent.TACTILE, "high_force": ContactEvent.HIGH_FORCE,
               "deviation": ContactEvent.DEVIATION}


def _duration(seconds: float) -> Duration:
    ns = max(0, round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class GlanceControllerNode(Node):
    """Thin ROS shell around GlanceSupervisor and GlanceMachine."""

    def __init__(self) -> None:
        super().__init__("glance_controller")
        params = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        zones_file = self.declare_parameter("zones_file", "").value
        self.world_frame = self.declare_parameter("world_frame", "world").value
        watchdog = float(self.declare_parameter("sensor_watchdog_timeout", 1.0).value)
        zones = ZoneConfig.load(zones_file or None).zones
        self.machine = GlanceMachine(GlanceParams.from_dict(params), zones)
        self._lock = threading.Lock()  # the supervisor: io thread vs watchdog vs goal
        self._in_service = False  # a request is being served (maybe still waiting to start)
        self._finished = threading.Event()
        self._result = None
        self._request = ("", 0.0, 0.0)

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
        topics = {k: sub.topic_name for k, sub in subs.items()}
        self.sup = GlanceSupervisor(self.machine, watchdog, topics, time.monotonic(),
                                    act=self._act, send=self._send, log=self._log)
        self.stop_client = io.create_client(Trigger, "controller/stop")
        group = ReentrantCallbackGroup()
        self._server = ActionServer(self, ExecuteGlance, "execute_glance", self._on_execute,
                                    goal_callback=lambda _g: GoalResponse.ACCEPT,
                                    cancel_callback=lambda _h: CancelResponse.ACCEPT,
                                    callback_group=group)
        self.create_timer(0.1, self._on_watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME),
                          callback_group=group)
        self.get_logger().info(f"execute_glance ready for zones {sorted(zones)}; inputs {topics}")

    # ------------------------------------------------------------------ inputs
    def _on_wrench(self, msg: WrenchStamped) -> None:
        f = msg.wrench.force
        with self._lock:
            self.sup.on_wrench(to_seconds(msg.header.stamp), (f.x, f.y, f.z), msg)

    def _on_pose(self, msg: PoseStamped) -> None:
        with self._lock:
            self.sup.on_pose(to_seconds(msg.header.stamp), msg, time.monotonic())

    def _on_ctrl_state(self, msg: ControllerState) -> None:
        tp = msg.target_pose.position
        report = ControllerReport(to_seconds(msg.header.stamp), msg.state, msg.message,
                                  (tp.x, tp.y, tp.z), msg.position_deviation)
        with self._lock:
            self.sup.on_controller(report, time.monotonic())

    def _on_event(self, msg: ContactEvent) -> None:
        if msg.source == self.get_name():
            return
        kind = {ContactEvent.DEVIATION: "deviation",
                ContactEvent.HIGH_FORCE: "high_force"}.get(msg.type)
        if kind is not None:
            with self._lock:
                self.sup.on_stop_event(Deviation(msg.value, msg.threshold, kind))

    def _on_tactile(self, msg: Image) -> None:
        with self._lock:
            self.sup.on_tactile(to_seconds(msg.header.stamp),
                                lambda: float(msg_to_image(msg).max()), msg, time.monotonic())

    def _on_watchdog(self) -> None:
        with self._lock:
            self.sup.on_watchdog(time.monotonic())

    # ------------------------------------------------------------------ outputs
    def _log(self, level: str, text: str) -> None:
        log_at(self, level, text)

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
            msg.header.stamp = stamp(max(tr.time, 0.0))
            self.pub_state.publish(msg)
        if action.result is not None:
            self._result = action.result
            self._finished.set()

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
        return self.sup.missing_input(time.monotonic(),
                                      self.pub_target.get_subscription_count() > 0,
                                      self.pub_target.topic_name)

    def _execute(self, goal_handle, req, res) -> None:
        wall0 = time.monotonic()
        why = self.machine.validate(req.zone, req.x, req.phi)
        if why is not None:
            return self._refuse(req, res, Outcome.INVALID, why)
        # A driver or controller that just (re)started may still be in discovery: give it a
        # moment (a target published before the controller matched would be lost, and a
        # lockstep sim would then wait forever for commands; a target before the controller
        # has joint states is rejected, and a lockstep sim then never advances).
        # Feedback meanwhile too: a client watching it knows this node is alive.
        next_feedback = wall0
        with self._lock:
            until = self.sup.input_deadline(wall0)
        while True:
            with self._lock:
                missing = self._missing_input()
            if missing is None or time.monotonic() >= until:
                break
            if time.monotonic() >= next_feedback:
                next_feedback += FEEDBACK_PERIOD
                with self._lock:
                    feedback = self._feedback()
                goal_handle.publish_feedback(feedback)
            time.sleep(0.02)
        with self._lock:
            missing = self._missing_input()
            if missing is not None:
                return self._refuse(req, res, Outcome.ERROR, missing)
            try:
                first = self.sup.begin(req.zone, req.x, req.phi, time.monotonic())
            except GlanceRequestError as exc:
                return self._refuse(req, res, exc.outcome, str(exc))
            self._request = (req.zone, float(req.x), float(req.phi))
            self._result = None
            self._finished.clear()
            self._send(first)
            limit = self.sup.result_deadline()
        cancelled = False
        while not self._finished.wait(timeout=FEEDBACK_PERIOD):
            with self._lock:
                if time.monotonic() - wall0 > limit:
                    self.sup.time_out(limit)
                    break
                if goal_handle.is_cancel_requested and not cancelled:
                    cancelled = True
                    self.sup.cancel()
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
                                    glance_id=m.glance_id, tactile_max=self.sup.tactile_max,
                                    contact_force=float(m.contact_force))
        fb.stamp = stamp(max(self.sup.now, 0.0))
        return fb

    def _fill(self, res: ExecuteGlance.Result, r, wall: float) -> None:
        res.outcome, res.message, res.glance_id = int(r.outcome), r.message, r.glance_id
        res.peak_force = float(r.peak_force)
        res.to_pos_duration = _duration(r.to_pos_duration)
        res.go_down_duration = _duration(r.go_down_duration)
        res.go_up_duration = _duration(r.go_up_duration)
        res.wall_time = wall
        image, wrench, pose = self.sup.event_sample()
        if r.outcome == Outcome.SUCCESS and image is not None:
            res.pressure = image
        if wrench is not None:
            res.wrench = wrench
        if pose is not None:
            res.sensor_pose = pose
        report = self.sup.contact_report(r)
        if report is not None:
            self._publish_event(EVENT_KINDS[report.kind], report.value, report.threshold,
                                wrench, pose)

    def _publish_event(self, kind: int, value: float, threshold: float,
                       wrench: WrenchStamped | None, pose: PoseStamped | None) -> None:
        msg = ContactEvent(type=kind, source=self.get_name(), value=float(value),
                           threshold=float(threshold))
        # stamp: when the event was detected (the tick that ended Go Down), not the glance's end
        captured = self.sup.captured
        msg.header.stamp = captured[2].header.stamp if captured is not None \
            else stamp(max(self.sup.now, 0.0))
        msg.header.frame_id = self.world_frame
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
