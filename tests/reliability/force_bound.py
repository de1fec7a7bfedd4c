"""Peak contact force at the physics rate: plain-loop glances whose F/T is read at every 1 ms
physics step, not only at the 125 Hz samples the nodes see (the bound is
1.2 x max_force on every pose; a rigid rim's impact lasts a few milliseconds)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from haptic_description.kinematics import Kinematics
from haptic_glance_controller.glance_machine import GlanceMachine, GlanceResult, Phase
from haptic_glance_controller.impedance_control import CartesianImpedanceController
from haptic_glance_controller.plain_loop import run_glance
from haptic_sim.simulator import HapticSimulator

OBJECTS = ("cuboid", "prism", "half_cylinder", "house")

# The 45 glances of the dataset recorded at 71bf92b whose 125 Hz peak was above 18 N, as
# (object, x, phi / (0.3 pi / 20)): steep tilts near the zone's ends, where the housing rim
# meets a slope, an edge or the table. Before the housing stop their 1 kHz peaks reached 38 N.
HARD_POSES: tuple[tuple[str, float, int], ...] = (
    ("cuboid", -1.0, -8), ("cuboid", -0.95, -9), ("cuboid", -0.95, 12), ("cuboid", -0.9, 14),
    ("cuboid", -0.9, 15), ("cuboid", -0.9, 16), ("cuboid", -0.9, 17), ("cuboid", -0.9, 18),
    ("half_cylinder", -0.9, -4), ("half_cylinder", -0.9, 17), ("half_cylinder", -0.85, 8),
    ("half_cylinder", -0.85, 12), ("half_cylinder", -0.85, 15), ("half_cylinder", -0.85, 16),
    ("half_cylinder", -0.8, 7), ("half_cylinder", -0.8, 8), ("half_cylinder", -0.8, 9),
    ("half_cylinder", -0.8, 10), ("half_cylinder", -0.8, 11), ("half_cylinder", -0.8, 12),
    ("half_cylinder", -0.8, 13), ("half_cylinder", -0.8, 14), ("half_cylinder", -0.8, 15),
    ("half_cylinder", -0.8, 16), ("half_cylinder", -0.75, -2), ("half_cylinder", -0.7, -2),
    ("half_cylinder", -0.7, 4), ("half_cylinder", -0.6, 2), ("half_cylinder", 0.55, -10),
    ("half_cylinder", 0.6, -5), ("house", -0.95, 9), ("house", -0.95, 11), ("house", -0.95, 12),
    ("house", 0.9, -20), ("house", 0.9, -19), ("house", 0.95, -14), ("house", 0.95, -13),
    ("house", 0.95, -12), ("house", 0.95, -11), ("house", 0.95, -9), ("house", 0.95, -7),
    ("house", 0.95, -5), ("house", 0.95, -4), ("house", 0.95, 0), ("house", 0.95, 4),
)
PHI_STEP = 0.3 * math.pi / 20  # the dataset grid's phi spacing (41 values over +-0.3 pi)


class PeakTrackingSim(HapticSimulator):
    """The simulator with its F/T read after every physics step once ``ref`` is set."""

    ref: np.ndarray | None = None
    peak: float = 0.0

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            super().step(1)
            if self.ref is not None:
                self.peak = max(self.peak, float(np.linalg.norm(self.wrench()[0] - self.ref)))


@dataclass
class PeakGlance:
    obj: str
    x: float
    phi: float
    result: GlanceResult
    peak_1khz: float  # N: max |F - F_free| over every physics step from Go Down on
    sim_time: float  # s


class ForceProbe:
    """Glances from a fresh arm (reset before each) with the 1 kHz peak."""

    def __init__(self, zone: str = "zone_1") -> None:
        self.zone = zone
        self.sim = PeakTrackingSim()
        self.kin = Kinematics.from_description()
        self.machine = _TaringMachine(self.sim, None, self.sim.config.zones)

    def glance(self, obj: str, x: float, phi: float) -> PeakGlance:
        sim = self.sim
        sim.reset()
        sim.place_object(obj, self.zone)
        sim.ref, sim.peak = None, 0.0
        ctrl = CartesianImpedanceController(self.kin)
        r = run_glance(sim, ctrl, self.machine, self.zone, x, phi, command_lag=1)
        sim.ref = None
        return PeakGlance(obj, x, phi, r.result, sim.peak, r.sim_time)


class _TaringMachine(GlanceMachine):
    """Arms the simulator's peak tracking with the F/T reading where Go Down starts (the plain
    loop's F_free for its 125 Hz peak)."""

    def __init__(self, sim: PeakTrackingSim, *args) -> None:
        super().__init__(*args)
        self._sim = sim

    def on_tick(self, *args, **kwargs):
        action = super().on_tick(*args, **kwargs)
        if self.phase == Phase.GO_DOWN and self._sim.ref is None:
            self._sim.ref = self._sim.wrench()[0]
        return action


def random_poses(n: int, seed: int) -> list[tuple[str, float, float]]:
    """n poses drawn from the dataset grid (every object, x and phi equally likely)."""
    rng = np.random.default_rng(seed)
    return [(OBJECTS[int(rng.integers(4))], -1.0 + 0.05 * int(rng.integers(41)),
             PHI_STEP * (int(rng.integers(41)) - 20)) for _ in range(n)]
