"""Test peer: serves haptic_msgs/ExecuteGlance and publishes a ContactEvent per request.

It answers with a 16x16 32FC1 image filled with x, the request echoed in `message`, and one
TACTILE ContactEvent whose value is phi, so a test can check both directions of the exchange.
"""

import sys

import rclpy
from haptic_msgs.msg import ContactEvent
from haptic_msgs.srv import ExecuteGlance
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class EchoGlanceServer(Node):
    def __init__(self) -> None:
        super().__init__("echo_glance_server")
        self.events = self.create_publisher(ContactEvent, "contact_events", 10)
        self.create_service(ExecuteGlance, "execute_glance", self.on_glance)
        self.count = 0

    def on_glance(self, req: ExecuteGlance.Request, res: ExecuteGlance.Response):
        self.count += 1
        event = ContactEvent(type=ContactEvent.TACTILE, source=self.get_name(), value=req.phi)
        event.header.stamp = self.get_clock().now().to_msg()
        self.events.publish(event)
        res.outcome = ExecuteGlance.Response.SUCCESS
        res.glance_id = self.count
        res.message = f"{req.zone} {req.x} {req.phi}"
        res.pressure.height = res.pressure.width = 16
        res.pressure.encoding = "32FC1"
        res.pressure.step = 16 * 4
        import numpy as np

        res.pressure.data = np.full((16, 16), req.x, dtype=np.float32).tobytes()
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
