"""What an arm backend gives the one arm-driver shell (`arm_driver_node.ArmDriverNode`).

The shell writes the driver contract's face once (docs/driver_contract.md: topics, QoS, the
CommandGuard before any backend, the lockstep and stamp rule, the stale-command hold,
`driver/info`); a backend is only the robot: the MuJoCo sim, the physics-free mock, the LWR4
over FRI. A backend is plain Python (no rclpy), so it is tested without ROS; `attach` is the
one place where it may add interfaces of its own (the sim's `sim/` services and `/tf_static`).

The shell (`arm_driver_node.run_driver(node_name, defaults, make_backend, args)`) declares its
own parameters and the backend's `defaults`, builds the backend with
`make_backend(backend_parameter_values, logger)`, and runs the cycle loop. A ValueError from
`apply` is a refused command: counted in `rejected_commands`, the last command held.

The CommandGuard runs in the shell, before any backend: robot.yaml's limits over the MJCF
description's joint ranges, or, when the backend has a `command_guard` attribute (a
`haptic_description.command_guard.CommandGuard`), that one (the sim's: its world's robot).

Threads: the shell calls every method from one thread (its cycle loop), so a backend needs no
locks of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


@dataclass
class ArmState:
    """One cycle's state. Arrays are in robot.yaml's joint order."""

    time: float  # s, the driver's clock: the stamp of every topic of this cycle
    position: np.ndarray  # rad
    velocity: np.ndarray  # rad/s
    effort: np.ndarray  # N m
    force: np.ndarray | None = None  # N, frame ft_sensor: backends that carry the F/T sensor
    torque: np.ndarray | None = None  # N m
    image: np.ndarray | None = None  # 16 x 16 float32 in [0, 1]: a cycle with a tactile frame


class DriverShell(Protocol):
    """What the shell offers a backend's `attach`."""

    def submit(self, fn: Callable[[], Any], wait: bool) -> Any:
        """Run fn in the cycle thread (between cycles); wait: return its result or raise."""

    def restart(self, driver_time: float | None = None) -> None:
        """Forget the last accepted command and the lockstep bookkeeping (after a reset);
        driver_time: the backend's clock after it (a sim reset: 0)."""

    def wait(self, seconds: float) -> None:
        """Sleep, running queued work (commands, service calls) in this thread as it comes:
        a paced free-running backend sleeps here inside `cycle`, so a command that arrives
        meanwhile applies from its next cycle (the work re-enters the backend: sleep only
        where apply() and the services may run)."""


class ArmBackend(Protocol):
    mode: str  # "sim" | "mock" | "hardware" (driver/info)
    clock: bool  # True: the backend's time starts at 0 and the shell publishes /clock
    state_rate: float  # Hz of driver time
    tactile_rate: float  # Hz of driver time: tactile/image's rate in driver/info
    carries_wrench: bool  # True: ArmState.force/torque are set (ft_sensor/wrench published)
    carries_tactile: bool  # True: ArmState.image is set on tactile cycles (tactile/image
    # published); False: another node of the driver publishes it (FRI: myrmex_driver and its
    # adapter), at the tactile_rate this backend reports
    lockstep: bool  # True: the backend advances only when the shell calls cycle()

    def measured(self) -> np.ndarray:
        """The measured joint positions now (the guard's reference, the stale hold)."""

    def apply(self, q: np.ndarray, stiffness: np.ndarray | None,
              damping: np.ndarray | None) -> None:
        """An accepted command (already through the CommandGuard), held until the next.
        None gains: keep the current ones. Damping is absolute (N m s/rad)."""

    def hold(self) -> None:
        """No command for command_timeout: hold the measured position."""

    def cycle(self, timeout: float) -> ArmState | None:
        """One cycle. Lockstep: advance one state period now. Free-running: wait for the next
        cycle (a paced sim step, the KRC's next measurement packet); None when none came within
        timeout s (a silent device: the shell publishes nothing for it)."""

    def state(self) -> ArmState:
        """The latest state (a lockstep shell publishes it again while it waits)."""

    def status(self) -> dict[str, str]:
        """Backend-specific `driver/info` status (FRI state, quality, statistics); may be
        empty."""

    def attach(self, node: Any, shell: DriverShell) -> None:
        """Add the backend's own ROS interfaces to the shell's node (may do nothing)."""

    def close(self) -> None:
        """Release the device (sockets, files); called once, on shutdown."""
