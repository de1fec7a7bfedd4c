"""Test peer: runs one execute_glance goal, waits for the ContactEvent, prints one JSON line."""

import json
import sys
import time

import numpy as np
import rclpy
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import ContactEvent
from rclpy.action import ActionClient
from rclpy.node import Node


def main() -> int:
    rclpy.init()
    node = Node("glance_caller")
    events: list[ContactEvent] = []
    node.create_subscription(ContactEvent, "contact_events", events.append, 10)
    client = ActionClient(node, ExecuteGlance, "execute_glance")
    feedback: list = []
    deadline = time.monotonic() + 20.0

    def spin_until(pred) -> bool:
        while not pred():
            if time.monotonic() > deadline:
                return False
            rclpy.spin_once(node, timeout_sec=0.05)
        return True

    # The subscription must be matched before the call, or the event could be missed.
    ok = spin_until(lambda: client.server_is_ready() and node.count_publishers("contact_events"))
    if not ok:
        print("glance_caller: server not found", file=sys.stderr)
        return 1
    sent = client.send_goal_async(ExecuteGlance.Goal(zone="zone_1", x=0.25, phi=-0.5),
                                  feedback_callback=lambda m: feedback.append(m.feedback))
    if not spin_until(sent.done) or not sent.result().accepted:
        print("glance_caller: goal not accepted", file=sys.stderr)
        return 1
    future = sent.result().get_result_async()
    if not spin_until(lambda: future.done() and events):
        print("glance_caller: no result or no event", file=sys.stderr)
        return 1
    res = future.result().result
    image = np.frombuffer(bytes(res.pressure.data), dtype=np.float32).reshape(16, 16)
    print(json.dumps({
        "outcome": res.outcome, "message": res.message, "image_mean": float(image.mean()),
        "event_type": events[0].type, "event_value": events[0].value,
        "event_source": events[0].source,
        "feedback": [f.tactile_max for f in feedback],
    }), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
