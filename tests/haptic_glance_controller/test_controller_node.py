"""The Cartesian controller node against a driver that falls silent: it goes to ERROR within
state_timeout and sends no command after (the driver holds its last one)."""

from __future__ import annotations

import time

import yaml
from haptic_bringup.graph_spec import share_dir
from haptic_description.kinematics import Kinematics
from haptic_description.robot import default_robot
from haptic_msgs.msg import CartesianTarget, ControllerState, JointImpedanceCommand
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

CONFIG = share_dir("haptic_glance_controller") / "config/cartesian_impedance_controller.yaml"


def test_a_silent_driver_puts_the_controller_in_error_within_state_timeout(ros_graph) -> None:
    g = ros_graph
    timeout = yaml.safe_load(CONFIG.read_text())["cartesian_impedance_controller"][
        "ros__parameters"]["state_timeout"]
    g.start("cartesian_impedance_controller", "haptic_glance_controller",
            "cartesian_controller_node", params=[str(CONFIG)])
    robot = default_robot()
    pub = g.node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    target = g.node.create_publisher(CartesianTarget, "target", 10)
    states: list[ControllerState] = []
    commands: list[tuple[float, JointImpedanceCommand]] = []
    g.node.create_subscription(ControllerState, "controller/state", states.append, 10)
    g.node.create_subscription(JointImpedanceCommand, "joint_impedance_command",
                               lambda m: commands.append((time.monotonic(), m)), 10)
    stamp = [0.0]

    def tick() -> None:  # one driver cycle: the joints stay at home (a stiff, slow robot)
        stamp[0] += robot.robot["cycle_time"]
        msg = JointState(name=list(robot.joints), position=robot.home.tolist())
        msg.header.stamp.sec, frac = divmod(stamp[0], 1.0)
        msg.header.stamp.sec = int(msg.header.stamp.sec)
        msg.header.stamp.nanosec = int(frac * 1e9)
        pub.publish(msg)

    def drive(until, seconds: float, what: str) -> None:
        end = time.monotonic() + seconds
        while not until():
            assert time.monotonic() < end, f"timed out waiting for {what}"
            tick()
            g.executor.spin_once(timeout_sec=0.008)

    drive(lambda: pub.get_subscription_count() > 0 and target.get_subscription_count() > 0
          and states, 20, "the controller")
    pos, quat = Kinematics.from_description().fk(robot.home)
    goal = CartesianTarget(max_linear_velocity=0.01)  # 5 cm at 1 cm/s: seconds of MOVING
    goal.pose.header.frame_id = "world"
    p, q = goal.pose.pose.position, goal.pose.pose.orientation
    p.x, p.y, p.z = float(pos[0]), float(pos[1]), float(pos[2]) - 0.05
    q.w, q.x, q.y, q.z = (float(v) for v in quat)
    # (re-sent until taken: the first messages after discovery can be lost)
    drive(lambda: (states[-1].state == ControllerState.MOVING and commands)
          or target.publish(goal), 10, "MOVING")
    silent = time.monotonic()  # the driver stops here
    g.spin_until(lambda: states[-1].state == ControllerState.ERROR, 5, "ERROR")
    took = time.monotonic() - silent
    assert took < timeout + 0.25, took  # + the 100 Hz check and DDS latency
    assert "stale" in states[-1].message
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        g.executor.spin_once(timeout_sec=0.05)
    assert not [c for t, c in commands if t > silent + 0.05]  # nothing sent after it stopped
