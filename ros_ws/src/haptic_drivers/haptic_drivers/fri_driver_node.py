"""`fri_driver`: the KUKA LWR4 on a KRC2 over FRI 1.x, behind the one arm-driver shell.

The shell (arm_driver_node) is the driver contract's face: joint_states with robot.yaml's joint
names, joint_impedance_command through the CommandGuard, the stale-command hold, driver/info
(mode "hardware", `status`: FRI state, quality, strategy, handshake, interface statistics).
fri_backend.FriBackend is the robot: the UDP remote of FRI, answering every measurement packet
at once. robot.yaml's cycle_time is the default period (the KRL program opens FRI with it).
"""

from __future__ import annotations

import sys
from typing import Any

from haptic_description.robot import default_robot

from .arm_driver_node import run_driver
from .fri_backend import DEFAULTS as BACKEND_DEFAULTS
from .fri_backend import FriBackend

NODE_NAME = "fri_driver"
# s: how long a Python thread may hold the GIL while another waits (CPython: 5 ms). The cycle
# thread answers the KRC while the executor thread takes commands and publishes; at the default
# an answer can wait a whole interval for the GIL, which at friOpen's 2 ms is a missed packet.
GIL_SWITCH_INTERVAL_S = 0.0002


def _defaults() -> dict[str, object]:
    robot = default_robot()
    return {**BACKEND_DEFAULTS, "cycle_time": float(robot.robot["cycle_time"])}


DEFAULTS: dict[str, object] = _defaults()


def make_backend(params: dict[str, object], logger: Any) -> FriBackend:
    """The backend with robot.yaml's default stiffness (sent until a command names gains)."""
    return FriBackend(params, default_robot().impedance.stiffness, logger)


def main(args: list[str] | None = None) -> int:
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    return run_driver(NODE_NAME, DEFAULTS, make_backend, args)


if __name__ == "__main__":
    sys.exit(main())
