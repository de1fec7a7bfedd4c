"""Test peer: calls execute_glance once, waits for the ContactEvent, prints one JSON line."""

import json
import sys
import time

import numpy as np
import rclpy
from haptic_msgs.msg import ContactEvent
from haptic_msgs.srv import ExecuteGlance
from rclpy.node import Node


def main() -> int:
    rclpy.init()
    node = Node("glance_caller")
    events: list[ContactEvent] = []
    node.create_subscription(ContactEvent, "contact_events", events.append, 10)
    client = node.create_client(ExecuteGlance, "execute_glance")
    deadline = time.monotonic() + 20.0

    def spin_until(pred) -> bool:
        while not pred():
            if time.monotonic() > deadline:
                return False
            rclpy.spin_once(node, timeout_sec=0.05)
        return True

    # The subscription must be matched before the call, or the event could be missed.
    ok = spin_until(lambda: client.service_is_ready() and node.count_publishers("contact_events"))
    if not ok:
        print("glance_caller: server not found", file=sys.stderr)
        return 1
    future = client.call_async(ExecuteGlance.Request(zone="zone_1", x=0.25, phi=-0.5))
    if not spin_until(lambda: future.done() and events):
        print("glance_caller: no response or no event", file=sys.stderr)
        return 1
    res = future.result()
    image = np.frombuffer(bytes(res.pressure.data), dtype=np.float32).reshape(16, 16)
    print(json.dumps({
        "outcome": res.outcome, "message": res.message, "image_mean": float(image.mean()),
        "event_type": events[0].type, "event_value": events[0].value,
        "event_source": events[0].source,
    }), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
