"""Test peer: an execute_glance server that answers its goals by a script, one word per goal
(argv[1], comma-separated; the last word repeats): `success`, `busy`, `error`, or `silent`
(one feedback, then nothing until the goal is cancelled). Prints `GOAL <n> <word>` per goal and
`CANCELED <n>` when a goal is cancelled."""

import sys
import time

import rclpy
from haptic_msgs.action import ExecuteGlance
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

R = ExecuteGlance.Result
OUTCOMES = {"success": R.SUCCESS, "busy": R.BUSY, "error": R.ERROR}


class ScriptedGlanceServer(Node):
    def __init__(self, script: list[str]) -> None:
        super().__init__("scripted_glance_server")
        self.script, self.count = script, 0
        self.server = ActionServer(self, ExecuteGlance, "execute_glance", self.on_glance,
                                   goal_callback=lambda _g: GoalResponse.ACCEPT,
                                   cancel_callback=lambda _h: CancelResponse.ACCEPT,
                                   callback_group=ReentrantCallbackGroup())

    def on_glance(self, goal_handle):
        word = self.script[min(self.count, len(self.script) - 1)]
        self.count += 1
        n = self.count
        print(f"GOAL {n} {word}", flush=True)
        goal_handle.publish_feedback(ExecuteGlance.Feedback(phase_name="GO_DOWN", glance_id=n))
        if word == "silent":
            while not goal_handle.is_cancel_requested:
                time.sleep(0.02)
            print(f"CANCELED {n}", flush=True)
            goal_handle.canceled()
            return R(outcome=R.CANCELED, glance_id=n, message="cancelled")
        res = R(outcome=OUTCOMES[word], glance_id=n, message=f"{word} {n}")
        if word == "success":
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return res


def main() -> int:
    rclpy.init()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(ScriptedGlanceServer(sys.argv[1].split(",")))
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
