"""Bare-MuJoCo haptic glance: the paper's To Pos / Go Down / Go Up on HapticSimulator directly.

Used by the tactile atlas, the unit tests and as the no-ROS baseline of benchmarks. It mirrors
the glance state machine: min-jerk joint move to the pose above (x, phi) at the approach height,
settle, descend along the zone's -z while holding the orientation (IK every control period,
fast far from any object, slow near contact), stop on the first event (tactile: any taxel >=
threshold; force: F/T contact force >= max_force; deviation: sensor lags its target by more than
max_deviation; bottom: reached min_height without touching), record, then lift.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .kinematics import Kinematics, zone_sensor_pose
from .simulator import HapticSimulator

PAD_HALF_DIAGONAL_XY = 0.048  # housing half-width (m): how far the tilted pad reaches below


@dataclass
class GlanceResult:
    """Outcome of one glance; image/wrench are taken at the event."""

    event: str  # tactile | force | deviation | bottom | ik_failed
    image: np.ndarray
    force: np.ndarray  # F/T force (sensor frame) at the event
    torque: np.ndarray
    contact_force: float  # |F - F_free| at the event (N): the force the object exerts
    height: float  # commanded pad-face height above the zone at the event (m)
    sensor_pos: np.ndarray  # actual sensor-frame position at the event (world)
    duration: float  # simulated time of the whole glance (s)
    steps: int
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.event == "tactile"


def min_jerk(s: float) -> float:
    """Min-jerk time scaling 0 -> 1 for s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def move_joints(sim: HapticSimulator, q_goal: np.ndarray, duration: float,
                period: float) -> int:
    """Min-jerk joint-space move of the command from the current target to q_goal."""
    q_start = sim.command()[0]
    n_ctrl = max(1, round(duration / period))
    per = max(1, round(period / sim.timestep))
    for k in range(1, n_ctrl + 1):
        sim.set_command(q_start + min_jerk(k / n_ctrl) * (q_goal - q_start))
        sim.step(per)
    return n_ctrl * per


def glance(sim: HapticSimulator, kin: Kinematics, zone: str, x: float, phi: float,
           lift: bool = True, **overrides: float) -> GlanceResult:
    """Run one glance at (x, phi) in ``zone``; ``overrides`` replace world.yaml glance keys."""
    p = {**sim.config.glance, **overrides}
    z = sim.config.zones[zone]
    period = float(p["control_period"])
    per = max(1, round(period / sim.timestep))
    t0, steps = sim.time, 0
    threshold = float(p["pressure_threshold"])

    q_cmd = sim.command()[0]
    q_above, ok = kin.ik_matrix(zone_sensor_pose(z, x, phi, float(p["approach_height"])), q_cmd)
    if not ok:
        f, t = sim.wrench()
        return GlanceResult("ik_failed", sim.tactile_image(), f, t, 0.0,
                            float(p["approach_height"]), sim.sensor_pose()[0], 0.0, 0)
    steps += move_joints(sim, q_above, float(p["move_time"]), period)
    n_settle = round(float(p["settle_time"]) / sim.timestep)
    sim.step(n_settle)
    steps += n_settle
    f_free = sim.wrench()[0]

    h = float(p["approach_height"])
    h_slow = (float(p["max_object_height"]) + float(p["slow_clearance"])
              + PAD_HALF_DIAGONAL_XY * abs(np.sin(phi)))
    h_min = float(p["min_height"])
    q_cmd = q_above
    event = "bottom"
    while h > h_min:
        h -= (float(p["fast_speed"]) if h > h_slow else float(p["slow_speed"])) * period
        target = zone_sensor_pose(z, x, phi, h)
        q_cmd, ok = kin.ik_matrix(target, q_cmd)
        if not ok:
            event = "ik_failed"
            break
        sim.set_command(q_cmd)
        sim.step(per)
        steps += per
        if sim.tactile_image().max() >= threshold:
            event = "tactile"
            break
        f = sim.wrench()[0]
        if np.linalg.norm(f - f_free) >= float(p["max_force"]):
            event = "force"
            break
        if np.linalg.norm(sim.sensor_pose()[0] - target[:3, 3]) >= float(p["max_deviation"]):
            event = "deviation"
            break

    image = sim.tactile_image()
    force, torque = sim.wrench()
    pos = sim.sensor_pose()[0]
    result = GlanceResult(event, image, force, torque, float(np.linalg.norm(force - f_free)),
                          h, pos, 0.0, 0)
    if lift:
        steps += move_joints(sim, q_above, float(p["lift_time"]), period)
    result.duration = sim.time - t0
    result.steps = steps
    return result
