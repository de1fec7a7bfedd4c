"""Operator mode: on a real robot nobody calls `sim/place_object`; a person places the object.

`Operator.ask(message)` waits until the operator confirms: at a terminal by pressing Enter,
otherwise (a script, a launcher that owns stdin) by a call of the `operator/confirm` service
(std_srvs/Trigger) of the asking node, which it offers while it waits. A timeout raises.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.node import Node
from std_srvs.srv import Trigger


class Operator:
    def __init__(self, node: Node, stdin=None, timeout: float = 600.0) -> None:
        self.node, self.timeout = node, timeout
        self.stdin = stdin if stdin is not None else sys.stdin
        self._confirmed = False
        self.service = node.create_service(Trigger, "operator/confirm", self._on_confirm)

    def _on_confirm(self, _req, res: Trigger.Response) -> Trigger.Response:
        self._confirmed = True
        res.success, res.message = True, "confirmed"
        return res

    def ask(self, message: str) -> None:
        """Print `message` and wait for Enter (a TTY) or operator/confirm; TimeoutError."""
        interactive = hasattr(self.stdin, "isatty") and self.stdin.isatty()
        how = "press Enter" if interactive else f"call {self.service.srv_name} (std_srvs/Trigger)"
        print(f"OPERATOR: {message}; then {how}", flush=True)
        self._confirmed = False
        if interactive:
            if self.stdin.readline() == "":
                raise TimeoutError("stdin closed before the operator confirmed")
            return
        deadline = time.monotonic() + self.timeout
        while not self._confirmed:
            if time.monotonic() > deadline:
                raise TimeoutError(f"nobody confirmed '{message}' in {self.timeout:g} s")
            rclpy.spin_once(self.node, timeout_sec=0.05)
