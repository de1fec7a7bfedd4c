"""`sim_node`: the MuJoCo world as a ROS 2 node, standing where the robot and sensor drivers stand.

The one arm-driver shell (`haptic_drivers.arm_driver_node`) over `SimBackend`: it publishes
what the real drivers publish (`/clock`, `joint_states`, `ft_sensor/wrench`, `tactile/image`),
takes what the KUKA takes in joint-impedance mode (`joint_impedance_command`, through the
CommandGuard), serves `driver/info` (mode "sim"), and the backend adds the sim-only `sim/`
services and `/tf_static` (haptic_sim.sim_backend).

Lockstep (`lockstep: true`): physics advances one state period per command that answers a new
state; each state is answered once, so exactly one command circulates per state and runs
repeat (the rule: arm_driver_node's docstring). With `lockstep_lag: 1` the command answering
state k is applied from state k+1 (a real FRI cycle's latency): the controller computes while
the physics steps, on two cores 1.4x the glances/s of `lockstep_lag: 0` (the plain loop's
`command_lag` runs the same schedule).
"""

from __future__ import annotations

import sys

from haptic_drivers.arm_driver_node import run_driver

from .sim_backend import SimBackend

# Parameters and their defaults; config/sim.yaml restates them with units and reasons (a test
# keeps the two equal). lockstep_lag, lockstep_republish_period and the frames of the sensor
# topics are the shell's; the others SimBackend's.
DEFAULTS: dict[str, object] = {
    "world_file": "", "seed": 0, "real_time_factor": 0.0, "lockstep": False, "lockstep_lag": 0,
    "state_rate": 125.0, "tactile_rate": 125.0, "lockstep_republish_period": 0.1,
    "world_frame": "world", "ft_frame": "ft_sensor", "tactile_frame": "myrmex_sensor",
}


def main(args: list[str] | None = None) -> int:
    return run_driver("haptic_sim", DEFAULTS, SimBackend, args)


if __name__ == "__main__":
    sys.exit(main())
