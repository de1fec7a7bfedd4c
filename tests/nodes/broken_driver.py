"""Test fixture: a deliberately broken driver (the mock driver with two contract violations).

Its guard clamps every command into the joint range and lets it through instead of rejecting
it (clause C6: refuse, never clamp), and it stamps its wrench with a frame the contract does
not name (C3).
"""

import sys

import numpy as np
from haptic_description.command_guard import Accepted, CommandGuard
from haptic_drivers.arm_driver_node import run_driver
from haptic_drivers.mock_backend import MockBackend
from haptic_drivers.mock_driver_node import DEFAULTS


class ClampingGuard(CommandGuard):
    def check(self, names, position, *_args, **_kwargs) -> Accepted:
        q = np.clip(np.nan_to_num(np.resize(np.asarray(position, float), len(self.joints))),
                    self.lower, self.upper)
        return Accepted(q, None, None)


class BrokenBackend(MockBackend):
    def __init__(self, p, logger) -> None:
        super().__init__(p, logger)
        g = self.command_guard
        self.command_guard = ClampingGuard(g.joints, g.lower, g.upper, g.max_stiffness,
                                           g.max_damping, g.max_step, g.timeout)


def main() -> int:
    return run_driver("mock_driver", {**DEFAULTS, "ft_frame": "ft_link"}, BrokenBackend)


if __name__ == "__main__":
    sys.exit(main())
