"""Agent-test fixtures: `plain_arm`, real MuJoCo glances without ROS."""

from __future__ import annotations

import numpy as np
import pytest


class PlainArm:
    """The graph's simulator, controller core and state machine in the plain loop
    (haptic_glance_controller.plain_loop, on the graph's command schedule): one arm, so each
    glance starts where the last one left it, as on the robot."""

    def __init__(self) -> None:
        from haptic_description.kinematics import Kinematics
        from haptic_glance_controller.glance_machine import GlanceMachine
        from haptic_glance_controller.impedance_control import CartesianImpedanceController
        from haptic_sim.simulator import HapticSimulator

        self.sim = HapticSimulator()
        self.ctrl = CartesianImpedanceController(Kinematics.from_description())
        self.machine = GlanceMachine(None, self.sim.config.zones)

    def place(self, obj: str, zone: str, dx: float = 0.0, dy: float = 0.0,
              dyaw: float = 0.0) -> None:
        self.sim.place_object(obj, zone, dx, dy, dyaw)

    def glance(self, zone: str, x: float, phi: float) -> np.ndarray | None:
        """The tactile image (16, 16) of a SUCCESS glance at (x, phi rad); None otherwise."""
        from haptic_glance_controller.plain_loop import run_glance

        r = run_glance(self.sim, self.ctrl, self.machine, zone, x, phi, command_lag=1)
        return r.image if r.result.outcome == 0 else None


@pytest.fixture(scope="module")
def plain_arm() -> PlainArm:
    """A fresh arm per test module (its glances depend on the arm's history)."""
    return PlainArm()
