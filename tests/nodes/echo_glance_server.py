"""Test peer: serves the haptic_msgs/ExecuteGlance action and publishes a ContactEvent per goal.

It sends one feedback (phase GO_DOWN, tactile_max = x), answers with a 16x16 32FC1 image filled
with x, the goal echoed in `message`, and one TACTILE ContactEvent whose value is phi, so a test
can check every direction of the exchange.
"""

import sys

import numpy as np
import rclpy
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import ContactEvent, GlanceState
from rclpy.action import ActionServer
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class EchoGlanceServer(Node):
    def __init__(self) -> None:
        super().__init__("echo_glance_server")
        self.events = self.create_publisher(ContactEvent, "contact_events", 10)
        self.server = ActionServer(self, ExecuteGlance, "execute_glance", self.on_glance)
        self.count = 0

    def on_glance(self, goal_handle):
        req = goal_handle.request
        self.count += 1
        goal_handle.publish_feedback(ExecuteGlance.Feedback(
            phase=GlanceState.GO_DOWN, phase_name="GO_DOWN", glance_id=self.count,
            tactile_max=req.x))
        event = ContactEvent(type=ContactEvent.TACTILE, source=self.get_name(), value=req.phi)
        event.header.stamp = self.get_clock().now().to_msg()
        self.events.publish(event)
        res = ExecuteGlance.Result(outcome=ExecuteGlance.Result.SUCCESS, glance_id=self.count,
                                   message=f"{req.zone} {req.x} {req.phi}")
        res.pressure.height = res.pressure.width = 16
        res.pressure.encoding = "32FC1"
        res.pressure.step = 16 * 4
        res.pressure.data = np.full((16, 16), req.x, dtype=np.float32).tobytes()
        goal_handle.succeed()
        return res


def main() -> int:
    rclpy.init()
    try:
        rclpy.spin(EchoGlanceServer())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
