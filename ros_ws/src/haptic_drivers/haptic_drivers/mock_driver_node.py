"""`mock_driver`: a physics-free driver that meets docs/driver_contract.md (MockRobot inside).

The one arm-driver shell (`arm_driver_node`) over `MockBackend`: it publishes what the MuJoCo
sim publishes (`/clock`, `joint_states`, `ft_sensor/wrench`, `tactile/image`), takes
`joint_impedance_command` through the same CommandGuard, serves `driver/info` (mode "mock"),
and the backend adds `sim/place_object` / `sim/info` for the recorded objects, so graphs, CLIs
and the collector run on it unchanged. `lockstep: true` advances one cycle per command that
answers a state not answered before (the sim's rule; as fast as the controllers allow,
reproducible); `lockstep: false` runs at `state_rate` of wall time.
"""

from __future__ import annotations

import sys

from haptic_dataset.dataset import DatasetError

from .arm_driver_node import run_driver
from .mock_backend import MockBackend

# Parameters and their defaults; config/mock_driver.yaml restates them (a test keeps the two
# equal). lockstep_republish_period and the frames of the sensor topics are the shell's.
DEFAULTS: dict[str, object] = {
    "dataset_file": "", "zones_file": "", "lockstep": True, "state_rate": 125.0,
    "lockstep_republish_period": 0.1, "lag": 0.02, "tool_weight": 3.8, "event_force": 2.0,
    "contact_stiffness": 500.0, "pad_half_extent": 0.048,
    "world_frame": "world", "ft_frame": "ft_sensor", "tactile_frame": "myrmex_sensor",
}


def main(args: list[str] | None = None) -> int:
    return run_driver("mock_driver", DEFAULTS, MockBackend, args,
                      errors=(ValueError, DatasetError, OSError))


if __name__ == "__main__":
    sys.exit(main())
