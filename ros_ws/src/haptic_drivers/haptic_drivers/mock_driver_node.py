"""`mock_driver`: a physics-free driver that meets docs/driver_contract.md (MockRobot inside).

Publishes what the MuJoCo sim publishes (`/clock`, `joint_states`, `ft_sensor/wrench`,
`tactile/image`), takes `joint_impedance_command` through the same CommandGuard, serves
`driver/info` (mode "mock"), and `sim/place_object` / `sim/info` for the recorded objects, so
graphs, CLIs and the collector run on it unchanged. `lockstep: true` advances one cycle per
command that answers a state not answered before (as the sim: a second command with the same
stamp only updates the command; as fast as the controllers allow, reproducible); `lockstep:
false` runs at
`state_rate` of wall time. One thread: nothing here blocks.
"""

from __future__ import annotations

import math
import sys
import time

from geometry_msgs.msg import PoseStamped, WrenchStamped
from ham_agent.dataset import DatasetError, load_dataset
from ham_agent.paths import default_dataset_path
from haptic_common.messages import image_to_msg, pose_to_msg, stamp, to_seconds
from haptic_common.spinning import run_node
from haptic_common.validation import STAMP_TOLERANCE, check_command_stamp
from haptic_common.zones import ZoneConfig
from haptic_description.command_guard import CommandGuard
from haptic_description.kinematics import Kinematics
from haptic_description.robot import default_robot
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo, GetSimInfo, PlaceObject
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState

from .mock_robot import MockParams, MockRobot

DEFAULTS: dict[str, object] = {
    "dataset_file": "", "zones_file": "", "lockstep": True, "state_rate": 125.0,
    "lockstep_republish_period": 0.1, "lag": 0.02, "tool_weight": 3.8, "event_force": 2.0,
    "contact_stiffness": 500.0, "pad_half_extent": 0.048,
    "world_frame": "world", "ft_frame": "ft_sensor", "tactile_frame": "myrmex_sensor",
}


class MockDriverNode(Node):
    def __init__(self) -> None:
        super().__init__("mock_driver")
        p = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        robot = default_robot()
        self.kin = Kinematics.from_description()
        self.guard = CommandGuard.for_robot(self.kin, robot)
        self.command_timeout = self.guard.timeout
        path = p["dataset_file"] or default_dataset_path()
        self.dataset_path = str(path)
        ds = load_dataset(path)
        zones = ZoneConfig.load(p["zones_file"] or None).zones
        params = MockParams(**{k: float(p[k]) for k in ("lag", "tool_weight", "event_force",
                                                        "contact_stiffness", "pad_half_extent")})
        self.robot = MockRobot(ds, zones, self.kin.fk_matrix, robot.home, params)
        self.rate = float(p["state_rate"])
        if not math.isfinite(self.rate) or self.rate <= 0:
            raise ValueError(f"state_rate must be > 0, got {self.rate}")
        self.dt = 1.0 / self.rate
        self.lockstep = bool(p["lockstep"])
        self.frames = {k: str(p[k]) for k in ("world_frame", "ft_frame", "tactile_frame")}
        self.rejected = 0
        self._last_pub_wall = 0.0
        self._stepped_stamp = -math.inf  # stamp of the last command that advanced (lockstep)

        qos = qos_profile_sensor_data
        self.pub_clock = self.create_publisher(
            Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_joints = self.create_publisher(JointState, "joint_states", qos)
        self.pub_wrench = self.create_publisher(WrenchStamped, "ft_sensor/wrench", qos)
        self.pub_tactile = self.create_publisher(Image, "tactile/image", qos)
        self.create_subscription(JointImpedanceCommand, "joint_impedance_command",
                                 self._on_command, 10)
        self.create_service(PlaceObject, "sim/place_object", self._on_place)
        self.create_service(GetSimInfo, "sim/info", self._on_sim_info)
        self.create_service(GetDriverInfo, "driver/info", self._on_driver_info)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.create_timer(float(p["lockstep_republish_period"]), self._republish,
                              clock=steady)
        else:
            self.create_timer(self.dt, self._tick, clock=steady)
        self.publish()
        self.get_logger().info(f"mock driver on {self.dataset_path}: zone {self.robot.zone}, "
                               f"objects {list(self.robot.objects)}, lockstep {self.lockstep}")

    # ------------------------------------------------------------------ commands and time
    def _on_command(self, msg: JointImpedanceCommand) -> None:
        st = to_seconds(msg.header.stamp)
        try:
            if self.lockstep:
                check_command_stamp(st, self.robot.time)
            ok = self.guard.check(msg.name, msg.position, msg.stiffness, msg.damping, msg.torque,
                                  measured=self.robot.q, now=time.monotonic())
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().error(f"rejected joint command (holding the last one): {exc}",
                                    throttle_duration_sec=1.0)
            ok = None
        if ok is not None:
            self.robot.set_command(ok.q)
        if self.lockstep:  # a refused command answers its state too: hold, and time goes on
            # a stamped command answers the state of its stamp, once (a later stamp answers
            # none: refused above, never recorded)
            if st and st <= self.robot.time + STAMP_TOLERANCE:
                if st <= self._stepped_stamp + 1e-9:
                    return
                self._stepped_stamp = st
            self._advance()

    def _tick(self) -> None:
        if self.guard.stale(time.monotonic()):
            self.robot.set_command(self.robot.q)  # stale commands: hold the measured position
            self.get_logger().warning(f"no joint command for {self.command_timeout:g} s: "
                                      "holding the measured position")
        self._advance()

    def _advance(self) -> None:
        self.robot.step(self.dt)
        self.publish()

    def _republish(self) -> None:
        if time.monotonic() - self._last_pub_wall > 0.05:
            self.publish()  # same stamps: nothing advanced

    def publish(self) -> None:
        r = self.robot
        ts = stamp(r.time)
        self._last_pub_wall = time.monotonic()
        self.pub_clock.publish(Clock(clock=ts))
        js = JointState(name=list(self.guard.joints), position=r.q.tolist(),
                        velocity=r.qdot.tolist(), effort=[0.0] * len(r.q))
        js.header.stamp = ts
        self.pub_joints.publish(js)
        force, torque, image = r.sensors()
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = ts, self.frames["ft_frame"]
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = force.tolist()
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = torque.tolist()
        self.pub_wrench.publish(w)
        self.pub_tactile.publish(image_to_msg(image, self.frames["tactile_frame"], r.time))

    # ------------------------------------------------------------------ services
    def _on_place(self, req: PlaceObject.Request, res: PlaceObject.Response):
        try:
            if req.dx or req.dy or req.dyaw:
                raise ValueError("the mock driver replays the recorded placement only "
                                 "(dx = dy = dyaw = 0)")
            self.robot.place(req.object or None, req.zone)
            res.success, res.message = True, f"placed {req.object or 'nothing'} in {req.zone}"
        except ValueError as exc:
            res.success, res.message = False, str(exc)
        return res

    def _on_sim_info(self, _req, res: GetSimInfo.Response):
        r = self.robot
        res.objects, res.zones = list(r.objects), [r.zone]
        zone = r.zones[r.zone]
        frame = PoseStamped()
        frame.header.frame_id = self.frames["world_frame"]
        frame.pose = pose_to_msg(zone.origin, (math.cos(zone.yaw / 2), 0.0, 0.0,
                                               math.sin(zone.yaw / 2)))
        res.zone_frames, res.zone_half_widths = [frame], [float(zone.half_width)]
        res.placed = [r.placed.get(r.zone, "")]
        res.joint_names = list(self.guard.joints)
        res.timestep, res.real_time_factor = self.dt, 0.0 if self.lockstep else 1.0
        res.lockstep, res.description = self.lockstep, f"mock driver over {self.dataset_path}"
        return res

    def _on_driver_info(self, _req, res: GetDriverInfo.Response):
        res.driver, res.mode = self.get_name(), "mock"
        self.guard.describe(res)
        res.command_timeout = self.command_timeout
        res.state_rate = res.tactile_rate = self.rate
        res.lockstep, res.rejected_commands = self.lockstep, self.rejected
        return res


def main(args: list[str] | None = None) -> int:
    return run_node(MockDriverNode, "mock_driver", args, errors=(ValueError, DatasetError, OSError))


if __name__ == "__main__":
    sys.exit(main())

