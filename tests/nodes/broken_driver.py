"""Test fixture: a deliberately broken driver (the mock driver with two contract violations).

It clamps every command into the joint range and follows it instead of rejecting it (clause
C6: refuse, never clamp), and stamps its wrench with a frame the contract does not name (C3).
"""

import sys

import numpy as np
from haptic_common.spinning import run_node
from haptic_drivers.mock_driver_node import MockDriverNode


class BrokenDriver(MockDriverNode):
    def __init__(self) -> None:
        super().__init__()
        self.frames["ft_frame"] = "ft_link"

    def _on_command(self, msg) -> None:
        q = np.clip(np.nan_to_num(np.resize(np.asarray(msg.position, float), 7)),
                    self.guard.lower, self.guard.upper)
        self.robot.set_command(q)


def main() -> int:
    return run_node(BrokenDriver, "broken_driver")


if __name__ == "__main__":
    sys.exit(main())
