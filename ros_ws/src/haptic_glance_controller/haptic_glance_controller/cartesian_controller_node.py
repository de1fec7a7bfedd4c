"""`cartesian_impedance_controller`: Cartesian targets in, joint-impedance commands out.

In the style of FZI's cartesian_controllers: PoseStamped / haptic_msgs/CartesianTarget targets,
joint states as feedback; the per-cycle logic (interpolation, IK on the shared robot description,
deviation monitoring) is plain Python in impedance_control.py. One control cycle runs per
received joint state, so the driver's rate (the FRI cycle) paces the loop, and the trajectory
runs on the driver's stamps (sim time in simulation). The force stop of probing motions runs in
the core too (at the control rate). A wall-clock timer asks the core whether the last joint
state is older than ``state_timeout`` (its stamp + the wall time since it arrived): a silent
driver also freezes sim time, which would hide its own staleness. The same check runs on each
joint state before its cycle (against the driver and the wall time since the last one handled),
so a gap the timer could not see (this process stopped or starved past ``state_timeout``) never
resumes a motion: ERROR, nothing sent until a new target.

A target that arrives while the last joint state is older than ``state_timeout`` (wall: a driver
that just resumed, whose first state is still on its way) waits for the next joint state and
starts from it, if one comes within ``state_timeout`` (else it is rejected): started on the old
state, the stale-state check would stop it at once. A driver restart (joint-state stamps go
back) resets the controller (IDLE, nothing sent); a stop request in ERROR leaves it in ERROR (a
hold of the last, stale, measured position could jump).
"""

from __future__ import annotations

import math
import sys
import time

import mujoco
import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from haptic_common.messages import msg_to_pose, pose_to_msg, to_seconds
from haptic_common.spinning import run_node
from haptic_description.kinematics import Kinematics
from haptic_msgs.msg import CartesianTarget, ContactEvent, ControllerState, JointImpedanceCommand
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .glance_machine import STOP_REQUESTED
from .impedance_control import DEFAULTS, CartesianImpedanceController, ControllerParams, State


class CartesianControllerNode(Node):
    """Thin ROS shell around CartesianImpedanceController."""

    def __init__(self) -> None:
        super().__init__("cartesian_impedance_controller")
        params = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        self.world_frame = self.declare_parameter("world_frame", "world").value
        self.base_frame = self.declare_parameter("base_frame", "lwr_base").value
        state_rate = float(self.declare_parameter("state_rate", 20.0).value)
        self.kin = Kinematics.from_description()
        self.ctrl = CartesianImpedanceController(self.kin, ControllerParams.from_dict(params))
        self.joint_names = list(self.kin.joint_names)
        self._base = _body_pose(self.kin.model, "lwr_base")  # world <- base, fixed
        self._rx_wall: float | None = None
        self._stamp = None
        self._q: np.ndarray | None = None
        self._last_state = -1
        self._pending: tuple[CartesianTarget, float] | None = None  # target, wall time

        self.pub_cmd = self.create_publisher(JointImpedanceCommand, "joint_impedance_command", 10)
        self.pub_state = self.create_publisher(ControllerState, "controller/state", 10)
        self.pub_pose = self.create_publisher(PoseStamped, "current_pose", 10)
        self.pub_event = self.create_publisher(ContactEvent, "contact_events", 10)
        self.create_subscription(JointState, "joint_states", self._on_joint_state,
                                 qos_profile_sensor_data)
        self.create_subscription(WrenchStamped, "ft_sensor/wrench", self._on_wrench,
                                 qos_profile_sensor_data)
        self.create_subscription(CartesianTarget, "target", self._on_target, 10)
        self.create_subscription(PoseStamped, "target_pose",
                                 lambda m: self._on_target(CartesianTarget(pose=m)), 10)
        self.create_service(Trigger, "controller/stop", self._on_stop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / state_rate, self._on_timer, clock=steady)
        self.get_logger().info(f"controlling {self.joint_names} on joint_states; "
                               f"poses in '{self.world_frame}' or '{self.base_frame}'")

    # ------------------------------------------------------------------ frames
    def _to_world(self, msg: PoseStamped) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = msg_to_pose(msg.pose)
        frame = msg.header.frame_id or self.world_frame
        if frame == self.world_frame:
            return pos, quat
        if frame == self.base_frame:
            bpos, bquat = self._base
            out_p, out_q = np.zeros(3), np.zeros(4)
            mujoco.mju_rotVecQuat(out_p, pos, bquat)
            mujoco.mju_mulQuat(out_q, bquat, quat)
            return out_p + bpos, out_q
        raise ValueError(f"target frame '{frame}' is neither '{self.world_frame}' nor "
                         f"'{self.base_frame}'")

    # ------------------------------------------------------------------ callbacks
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            q = np.array([msg.position[list(msg.name).index(n)] for n in self.joint_names])
        except (ValueError, IndexError):
            self.get_logger().error(f"joint_states lacks joints {self.joint_names}",
                                    throttle_duration_sec=2.0)
            return
        rx, t = time.monotonic(), to_seconds(msg.header.stamp)
        if self._stamp is not None and t < to_seconds(self._stamp):
            # Driver restarted (its clock went back): nothing from before is valid any more.
            self.get_logger().warning("joint_states time went backwards: driver restarted, "
                                      "controller reset")
            self.ctrl.reset()
        elif self._stamp is not None and max(t - to_seconds(self._stamp), rx - self._rx_wall) \
                > self.ctrl.params.state_timeout:
            # No joint state handled here for longer than state_timeout, in driver time (a
            # free-running driver held the old command meanwhile) or wall time (a lockstep
            # driver waited; this process was stopped or starved, or the driver was silent):
            # the motion is stale, as the timer finds when it gets to run first; never resume
            # it on the first state after the gap.
            gap = max(t - to_seconds(self._stamp), rx - self._rx_wall)
            self._check_age(to_seconds(self._stamp) + gap)
        self._rx_wall, self._stamp, self._q = rx, msg.header.stamp, q
        if self._pending is not None:  # a target that waited for this fresh state
            target, _ = self._pending
            self._pending = None
            self._apply_target(target)  # its own cycle and state
            return
        self._cycle()

    def _cycle(self) -> None:
        """One control cycle on the last measured state: command out, events, state."""
        t = to_seconds(self._stamp)
        cmd = self.ctrl.update(self._q, t, t)
        if cmd is not None:
            out = JointImpedanceCommand(name=self.joint_names, position=cmd.q.tolist(),
                                        stiffness=cmd.stiffness.tolist(),
                                        damping=cmd.damping.tolist())
            out.header.stamp = self._stamp
            self.pub_cmd.publish(out)
            if cmd.event is not None:
                self._publish_deviation(cmd.event)
        if self.ctrl.state != self._last_state:
            self._publish_state()
        else:
            self._publish_pose()

    def _publish_pose(self) -> None:
        """The measured tool pose every cycle (the glance records it at its event)."""
        st = self.ctrl.status()
        if st.actual_pos is not None:
            pose = PoseStamped(pose=pose_to_msg(st.actual_pos, st.actual_quat))
            pose.header.frame_id, pose.header.stamp = self.world_frame, self._stamp
            self.pub_pose.publish(pose)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        f = msg.wrench.force
        self.ctrl.observe_force((f.x, f.y, f.z))

    def _on_target(self, msg: CartesianTarget) -> None:
        if self._rx_wall is not None \
                and time.monotonic() - self._rx_wall > self.ctrl.params.state_timeout:
            self._pending = (msg, time.monotonic())  # see the module docstring
            return
        self._pending = None
        self._apply_target(msg)

    def _apply_target(self, msg: CartesianTarget) -> None:
        try:
            pos, quat = self._to_world(msg.pose)
            limits = self.ctrl.params.limits.with_defaults(
                msg.max_linear_velocity, msg.max_linear_acceleration,
                msg.max_angular_velocity, msg.max_angular_acceleration)
            now = to_seconds(self._stamp) if self._stamp is not None else -math.inf
            self.ctrl.set_target(pos, quat, limits,
                                 list(msg.joint_stiffness) or None, list(msg.joint_damping) or None,
                                 msg.deviation_threshold or None, now=now,
                                 max_contact_force=float(msg.max_contact_force))
        except ValueError as exc:
            self.get_logger().error(f"target rejected: {exc}")
            self.ctrl.message = f"target rejected: {exc}"
            self._publish_state()
            return
        # Command at once: a lockstep driver advances only on commands, so waiting for its
        # next state would stall the motion for a whole republish period.
        self._cycle()
        self._publish_state()

    def _on_stop(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.ctrl.state == State.ERROR:
            # Sending nothing already: the driver holds. A hold of the last measured position
            # would be stale (a lost or restarted driver), so stay in ERROR.
            res.success = True
            res.message = f"in ERROR ({self.ctrl.message}): sending nothing, the driver holds"
            self._pending = None
            self._publish_state()
            return res
        self._pending = None
        self.ctrl.stop(STOP_REQUESTED)
        self._publish_state()
        res.success, res.message = True, "holding the current pose"
        return res

    def _check_age(self, now: float) -> None:
        before = self.ctrl.state
        if not self.ctrl.check_state_age(now) and before != self.ctrl.state:
            self.get_logger().error(self.ctrl.message)

    def _on_timer(self) -> None:
        if self._pending is not None \
                and time.monotonic() - self._pending[1] > self.ctrl.params.state_timeout:
            self._pending = None
            why = (f"target rejected: no joint state within {self.ctrl.params.state_timeout:g} s "
                   "of it (driver lost?)")
            self.get_logger().error(why)
            self.ctrl.message = why
        if self._rx_wall is not None:
            self._check_age(to_seconds(self._stamp) + (time.monotonic() - self._rx_wall))
        self._publish_state()

    # ------------------------------------------------------------------ outputs
    def _publish_state(self) -> None:
        st = self.ctrl.status()
        self._last_state = st.state
        msg = ControllerState(state=int(st.state), position_deviation=float(st.position_deviation),
                              orientation_deviation=float(st.orientation_deviation),
                              max_joint_deviation=float(st.max_joint_deviation),
                              message=st.message)
        msg.header.frame_id = self.world_frame
        if self._stamp is not None:
            msg.header.stamp = self._stamp
        for field, p, q in (("actual_pose", st.actual_pos, st.actual_quat),
                            ("desired_pose", st.desired_pos, st.desired_quat),
                            ("target_pose", st.target_pos, st.target_quat)):
            if p is not None:
                setattr(msg, field, pose_to_msg(p, q))
        self.pub_state.publish(msg)
        self._publish_pose()

    def _publish_deviation(self, ev) -> None:
        force = ev.kind == "high_force"
        msg = ContactEvent(type=ContactEvent.HIGH_FORCE if force else ContactEvent.DEVIATION,
                           source=self.get_name(), value=float(ev.value),
                           threshold=float(ev.threshold),
                           sensor_pose=pose_to_msg(ev.actual_pos, ev.actual_quat))
        if ev.force is not None:
            msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = ev.force.tolist()
        msg.header.frame_id = self.world_frame
        msg.header.stamp = self._stamp
        self.pub_event.publish(msg)
        what = (f"HIGH_FORCE {ev.value:.1f} N > {ev.threshold:g} N" if force else
                f"DEVIATION {ev.value * 1e3:.1f} mm > {ev.threshold * 1e3:.1f} mm")
        self.get_logger().warning(f"{what}: motion stopped")


def _body_pose(model: mujoco.MjModel, body: str) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    b = model.body(body).id
    return data.xpos[b].copy(), data.xquat[b].copy()


def main(args: list[str] | None = None) -> int:
    return run_node(CartesianControllerNode, "cartesian_impedance_controller", args)


if __name__ == "__main__":
    sys.exit(main())
