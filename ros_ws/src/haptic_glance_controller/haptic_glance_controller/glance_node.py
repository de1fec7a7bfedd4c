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
dead driver also freezes sim time) or the Cartesian controller does (no `controller/state`
heartbeat: a lockstep sim then re-publishes its held state, so sensor data alone keeps coming)
or the driver's clock stands still (a lockstep driver not taking the controller's commands); a
controller ERROR (e.g. "joint state stale ... driver lost?") ends it at once. A glance ended
for a lost controller sends it no stop request (one delivered late would stop a later glance).
Every goal gets feedback at 10 Hz wall, also while it waits for its inputs, so a client can
tell a lost glance controller from a slow glance (ham_agent does).

Driver restarts (its clock goes back: a new driver process, `sim/reset`): a glance running then
ends ERROR naming the restart, but one that has only just started (To Pos, at most
RESYNC_WINDOW of glance time: the rewound stamps raced the goal, e.g. a goal sent right after
`sim/reset`) starts its To Pos again on the new clock once the controller has followed the
restart too (a `current_pose` stamped on the new clock), instead of failing. Until it has,
controller (and F/T) messages stamped after the newest tactile image (+ SYNC_TOLERANCE) predate
the restart, and are ignored.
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


_CTRL_NAMES = {ControllerState.IDLE: "IDLE", ControllerState.MOVING: "MOVING",
               ControllerState.REACHED: "REACHED", ControllerState.STOPPED: "STOPPED",
               ControllerState.ERROR: "ERROR"}
HISTORY = 1024  # messages of pose / wrench kept: 8 s at 125 Hz, more than a Go Up
# s of glance time: a driver restart seen this early in To Pos may predate the goal (its
# rewound stamps were still on their way); the arm has moved < 5 mm (1 m/s^2): start over.
RESYNC_WINDOW = 0.1
# s: right after a driver restart, a controller message (stamped with the joint state it
# answers) stamped later than the newest tactile image by more than this is from before the
# restart (in one driver epoch they trail the images, at a tactile rate of 20 Hz or more)
SYNC_TOLERANCE = 0.05
MAX_RESYNCS = 3  # per glance: restarts that keep coming are a failure, not a race
FEEDBACK_PERIOD = 0.1  # s wall: feedback, also while a goal waits for its inputs
# s wall: a goal waits for missing inputs 2 x sensor_watchdog_timeout, or until this long after
# this node started (its own subscriptions may still be in discovery: > 2 s seen on a loaded
# 2-core machine after a restart)
STARTUP_GRACE_S = 10.0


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
        self._last_rx: float | None = None  # wall time of the last tactile image
        self._advanced = 0.0  # wall time the driver's clock last moved on (or a glance began)
        self._ctrl_rx: float | None = None  # wall time of the last controller/state
        self._ctrl_ok = False  # a non-ERROR controller state arrived since the glance began
        self._pose_stamp: float | None = None  # newest current_pose stamp (rewinds)
        self._pose_rx: float | None = None  # wall time of the last current_pose kept
        self._resync_since: float | None = None  # wall: waiting to start To Pos again
        self._following = False  # the driver restarted; the controller has not followed yet
        self._resyncs = 0
        self._last_watchdog: float | None = None
        self._now = 0.0
        self._captured: tuple[Image | None, Time] | None \
            = None
        self._event_ctrl: ControllerState | None = None  # controller state at the event

        self._started = time.monotonic()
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
    def _stale(self, header) -> bool:
        """Since a driver restart, until the controller follows: stamped past the newest tactile
        image, so from before the restart (see SYNC_TOLERANCE)."""
        return self._following and to_seconds(header.stamp) > self._now + SYNC_TOLERANCE

    def _on_wrench(self, msg: WrenchStamped) -> None:
        if self._stale(msg.header):
            return
        self._wrench = msg
        self._wrenches.append(msg)

    def _on_pose(self, msg: PoseStamped) -> None:
        t = to_seconds(msg.header.stamp)
        rewound = self._pose_stamp is not None and t < self._pose_stamp
        self._pose_stamp = t
        if self._stale(msg.header):
            return
        if rewound:  # the controller saw a driver restart (maybe before this node did)
            with self._lock:
                self._poses.clear()
                if self.machine.busy and self._resync_since is None \
                        and self.machine.can_restart(self._now, RESYNC_WINDOW):
                    self._begin_resync("the Cartesian controller's clock went back")
        self._pose, self._pose_rx = msg, time.monotonic()
        self._following = False  # the controller is on the driver's clock
        self._poses.append(msg)

    def _on_ctrl_state(self, msg: ControllerState) -> None:
        self._ctrl_rx = time.monotonic()
        if self._stale(msg.header):
            return
        self._ctrl_state, self._ctrl_msg = msg.state, msg
        if msg.state != ControllerState.ERROR:
            self._ctrl_ok = True
            return
        with self._lock:
            # An ERROR after a healthy state of this glance is new (one publisher: in order);
            # one before it may be the error our first target is about to clear.
            if self.machine.busy and self._ctrl_ok and self._resync_since is None:
                self.get_logger().error(f"controller error: {msg.message}")
                self._act(self.machine.abort(self._now, Outcome.ERROR,
                                             f"controller error: {msg.message}"))

    def _on_event(self, msg: ContactEvent) -> None:
        if msg.source == self.get_name():
            return
        if msg.type == ContactEvent.DEVIATION:
            self._deviation = _Deviation(msg.value, msg.threshold)
        elif msg.type == ContactEvent.HIGH_FORCE:
            self._deviation = _Deviation(msg.value, msg.threshold, "high_force")

    def _on_tactile(self, msg: Image) -> None:
        t = to_seconds(msg.header.stamp)
        with self._lock:
            if t < self._now:  # the driver restarted: its old readings mean nothing now
                self._on_restart(self._now, t)
            self._last_rx = time.monotonic()
            if t != self._now:
                self._advanced = self._last_rx
            self._now = t
            if not self.machine.busy:
                return
            if self._resync_since is not None:
                self._try_resync()
                return
            img = msg_to_image(msg)
            w = self._wrench.wrench.force if self._wrench is not None else None
            force = np.array([w.x, w.y, w.z]) if w is not None else None
            ctrl = self._ctrl_msg
            tp = ctrl.target_pose.position if ctrl is not None else None
            self._tactile_max = float(img.max())
            action = self.machine.on_tick(self._now, self._ctrl_state, self._tactile_max, force,
                                          self._deviation,
                                          None if tp is None else (tp.x, tp.y, tp.z),
                                          "" if ctrl is None else ctrl.message)
            self._deviation = None
            if action.capture:
                self._captured = (msg, msg.header.stamp)
            elif any(tr.state == Phase.GO_UP for tr in action.transitions):
                # a failed Go Down (force, deviation, ...): the pose and wrench of the stop
                self._captured = (None, msg.header.stamp)
            if action.capture or any(tr.state == Phase.GO_UP for tr in action.transitions):
                self._event_ctrl = ctrl
            self._act(action)

    def _on_restart(self, before: float, t: float) -> None:
        """The driver's clock went back from `before` to `t` (under the lock): forget what it
        said before; a running glance ends ERROR, or re-syncs if it has only just begun."""
        def newer(m) -> bool:
            return m is not None and to_seconds(m.header.stamp) > t + SYNC_TOLERANCE

        self._following = True
        if newer(self._wrench):
            self._wrench = None
        if newer(self._pose):
            self._pose = None
        if newer(self._ctrl_msg):
            self._ctrl_msg, self._ctrl_state = None, ControllerState.IDLE
        self._poses.clear()
        self._wrenches.clear()
        self._deviation = None
        if not self.machine.busy:
            self.get_logger().warning(f"the driver's clock went back ({before:.3f} -> {t:.3f} s):"
                                      " driver restarted")
        elif self._resync_since is not None or self.machine.can_restart(before, RESYNC_WINDOW):
            self._begin_resync(f"the driver's clock went back ({before:.3f} -> {t:.3f} s)")
        else:
            why = (f"driver restarted during the glance (its clock went back from "
                   f"{before:.3f} s to {t:.3f} s)")
            self.get_logger().error(why)
            self._act(self.machine.abort(before, Outcome.ERROR, why))

    def _begin_resync(self, why: str) -> None:
        """The glance has only just begun and the driver restarted (under the lock): hold it
        until the controller follows, then start its To Pos again (see the module docstring)."""
        self._resyncs += 1
        if self._resyncs > MAX_RESYNCS:
            self._resync_since = None
            self._act(self.machine.abort(self._now, Outcome.ERROR,
                                         f"driver restarted during the glance ({why}; "
                                         f"{self._resyncs} restarts as it began)"))
            return
        if self._resync_since is None:
            self._resync_since = time.monotonic()
        self.get_logger().warning(f"{why} as the glance began: re-syncing, then To Pos again")

    def _try_resync(self) -> None:
        """(Under the lock, on a tactile image of the new clock.) Once the controller has
        followed the restart (a current_pose on the new clock) send To Pos again."""
        if self._pose is not None and self._wrench is not None:
            self._resync_since = None
            self._ctrl_ok = False
            self._advanced = time.monotonic()
            self._send(self.machine.restart(self._now))
            self.get_logger().info(f"re-synced on the driver's new clock at {self._now:.3f} s")
        elif time.monotonic() - self._resync_since > self.watchdog:
            self._resync_since = None
            what = self._topics["pose" if self._pose is None else "wrench"]
            self._act(self.machine.abort(self._now, Outcome.ERROR,
                                         f"driver restarted as the glance began, and no "
                                         f"'{what}' on its new clock for {self.watchdog:g} s"))

    def _on_watchdog(self) -> None:
        mono = time.monotonic()
        gap = mono - (self._last_watchdog if self._last_watchdog is not None else mono)
        self._last_watchdog = mono
        if gap > self.watchdog:  # this process did not run (stopped, starved): it cannot tell
            # who else was silent, and the io thread has yet to catch up; give every input a
            # full watchdog period from now
            self.get_logger().warning(f"glance controller stalled for {gap:.1f} s")
            with self._lock:
                self._last_rx = self._ctrl_rx = self._advanced = mono
                if self._resync_since is not None:
                    self._resync_since = mono
            return
        with self._lock:
            if not self.machine.busy:
                return
            silent_sensors = mono - (self._last_rx if self._last_rx is not None else -math.inf)
            silent_ctrl = mono - (self._ctrl_rx if self._ctrl_rx is not None else -math.inf)
            # both silent: blame the one silent longer (a lost controller leaves a lockstep
            # driver re-publishing at 10 Hz; a lost driver leaves the controller's heartbeat)
            if silent_sensors > self.watchdog and not silent_ctrl > silent_sensors:
                self.get_logger().error(f"no tactile data for {self.watchdog:g} s: aborting")
                self._act(self.machine.abort(self._now, Outcome.ERROR,
                                             f"sensor data lost for {self.watchdog:g} s "
                                             "(driver or simulator down?)"))
            elif silent_ctrl > self.watchdog:
                why = (f"Cartesian controller lost: no '{self._topics['state']}' for "
                       f"{self.watchdog:g} s (is cartesian_impedance_controller running?)")
                self.get_logger().error(why)
                action = self.machine.abort(self._now, Outcome.ERROR, why)
                # No stop request: it cannot act now, and one delivered when it is back (a
                # stopped process, DDS repairing the lost sample seconds later) would stop a
                # later glance. Back, it finds its state stale: ERROR, nothing sent.
                action.stop = False
                self._act(action)
            elif self._resync_since is not None:
                if mono - self._resync_since > self.watchdog:
                    self._try_resync()
            elif mono - self._advanced > self.watchdog:
                # Data keeps coming but the driver's clock stands still: a lockstep driver
                # re-publishing its held state while it waits for a command it takes
                ctrl = self._ctrl_msg
                state = "no state" if ctrl is None else (
                    f"{_CTRL_NAMES.get(ctrl.state, ctrl.state)}"
                    + (f": {ctrl.message}" if ctrl.message else ""))
                why = (f"the driver's clock stood still for {self.watchdog:g} s at "
                       f"{self._now:.3f} s (a lockstep driver not taking the controller's "
                       f"commands?); controller {state}")
                self.get_logger().error(why)
                self._act(self.machine.abort(self._now, Outcome.ERROR, why))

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
        if self._ctrl_rx is None or time.monotonic() - self._ctrl_rx >= self.watchdog:
            return (f"no Cartesian controller state on '{self._topics['state']}' for "
                    f"{self.watchdog:g} s: is cartesian_impedance_controller running?")
        if self._pose is None or time.monotonic() - self._pose_rx >= self.watchdog:
            # a (re)started controller publishes it only once it has joint states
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
        # Feedback meanwhile too: a client watching it knows this node is alive.
        next_feedback = wall0
        until = max(wall0 + 2 * self.watchdog, self._started + STARTUP_GRACE_S)
        while self._missing_input() is not None and time.monotonic() < until:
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
                first = self.machine.start(req.zone, req.x, req.phi, self._now)
            except GlanceRequestError as exc:
                return self._refuse(req, res, exc.outcome, str(exc))
            self._request = (req.zone, float(req.x), float(req.phi))
            self._captured, self._deviation, self._result = None, None, None
            self._event_ctrl, self._resync_since, self._resyncs = None, None, 0
            self._ctrl_ok = False
            self._advanced = time.monotonic()
            self._finished.clear()
            self._send(first)
        p = self.machine.params
        limit = p.to_pos_timeout + p.go_down_timeout + p.go_up_timeout + 10 * self.watchdog
        cancelled = False
        while not self._finished.wait(timeout=FEEDBACK_PERIOD):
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
        if r.outcome == Outcome.HIGH_FORCE and math.isfinite(r.event_force):
            self._publish_event(ContactEvent.HIGH_FORCE, r.event_force,
                                self.machine.params.max_force)
        elif r.outcome == Outcome.DEVIATION:
            # ContactEvent's DEVIATION value is the tool position deviation [m]: the
            # controller's event (value, threshold in m), else its state at the event
            dev = r.deviation
            if getattr(dev, "value", None) is not None:
                self._publish_event(ContactEvent.DEVIATION, dev.value, dev.threshold)
            elif self._event_ctrl is not None:
                p = self.machine.params
                moving = r.decided_in in (Phase.TO_POS, Phase.GO_UP)
                thr = p.move_deviation_threshold if moving else p.probe_deviation_threshold
                self._publish_event(ContactEvent.DEVIATION,
                                    self._event_ctrl.position_deviation, thr)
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
        # stamp: when the event was detected (the tick that ended Go Down), not the glance's end
        msg.header.stamp = self._captured[1] if self._captured is not None \
            else self._stamp(self._now)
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
