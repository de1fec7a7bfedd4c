"""The adversarial glance set, through the real glance graph.

Glances the dataset never asks for: random poses over the whole pose space, empty zones, objects
placed off-centre and rotated, and an unexpected tall obstacle (a 12 cm box, twice the tallest
object the glance machine plans its fast descent for). Per glance it records the outcome, the
peak contact force the glance reports, the largest force in the F/T stream the test node saw,
and the time from first contact (|F - F_free| > CONTACT_N in Go Down) to the stop (the glance
entering Go Up), both in driver time.

Used by tests/reliability/test_adversarial.py (a small seeded set inside `make test`) and by
`make reliability` (HAPTIC_FULL_RELIABILITY=1: the full set; figures in docs/reliability.md).
"""

from __future__ import annotations

import math
import statistics
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml
from geometry_msgs.msg import WrenchStamped
from haptic_common.messages import to_seconds
from haptic_common.zones import PHI_LIMIT, X_LIMIT
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import GlanceState
from haptic_msgs.srv import PlaceObject
from rclpy.qos import qos_profile_sensor_data

OBJECTS = ("cuboid", "prism", "half_cylinder", "house")
OBSTACLE = "tall_obstacle"
OBSTACLE_SPEC = {"shape": "box", "width": 0.04, "length": 0.04, "height": 0.12,
                 "rgba": [0.5, 0.5, 0.5, 1.0]}
CONTACT_N = 1.0  # N: |F - F_free| that counts as first contact
ZONE = "zone_1"
R = ExecuteGlance.Result
OUTCOME = {v: k for k, v in vars(R).items() if k.isupper() and isinstance(v, int)}


@dataclass(frozen=True)
class Case:
    kind: str  # random | offset | empty | obstacle
    obj: str | None
    x: float
    phi: float
    dx: float = 0.0
    dy: float = 0.0
    dyaw: float = 0.0


def world_with_obstacle(out_dir: Path) -> Path:
    """The installed world file plus the tall obstacle (parked until placed): the sim's world
    stays one file; only this run adds an object."""
    from haptic_sim import paths

    raw = yaml.safe_load(paths.config_path().read_text())
    raw["objects"][OBSTACLE] = dict(OBSTACLE_SPEC)
    path = Path(out_dir) / "world_with_obstacle.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def glance_set(n: int, seed: int = 0) -> list[Case]:
    """n seeded cases: 50 % random poses on centred objects, 25 % off-centre and rotated
    objects, 10 % empty zone, 15 % the tall obstacle somewhere in the zone."""
    rng = np.random.default_rng(seed)
    # 20 kinds, interleaved so that any prefix of 8 or more has every kind
    kinds = ["random", "obstacle", "offset", "empty", "random", "offset", "random", "obstacle",
             "random", "offset", "random", "random", "obstacle", "offset", "random", "empty",
             "random", "offset", "random", "random"]
    cases = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        x = float(rng.uniform(-X_LIMIT, X_LIMIT))
        phi = float(rng.uniform(-PHI_LIMIT, PHI_LIMIT))
        if kind == "random":
            cases.append(Case(kind, OBJECTS[i % 4], x, phi))
        elif kind == "offset":
            cases.append(Case(kind, OBJECTS[i % 4], x, phi, float(rng.uniform(-0.02, 0.02)),
                              float(rng.uniform(-0.02, 0.02)),
                              float(rng.uniform(-math.pi / 6, math.pi / 6))))
        elif kind == "empty":
            cases.append(Case(kind, None, x, phi))
        else:  # the obstacle under the glance line, somewhere near the pad's footprint
            cases.append(Case(kind, OBSTACLE, x, phi, float(rng.uniform(-0.06, 0.06)),
                              float(rng.uniform(-0.02, 0.02))))
    return cases


class AdversarialRun:
    """Runs cases on a started glance stack (RosGraph with sim, controller, glance node)."""

    def __init__(self, graph) -> None:
        self.g = graph
        self.wrenches: list[tuple[float, np.ndarray]] = []
        self.states: list[GlanceState] = []
        graph.node.create_subscription(
            WrenchStamped, "ft_sensor/wrench",
            lambda m: self.wrenches.append((to_seconds(m.header.stamp), np.array(
                [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]))),
            qos_profile_sensor_data)
        graph.node.create_subscription(GlanceState, "glance/state", self.states.append, 100)
        self.glance = graph.action_client(ExecuteGlance, "execute_glance", timeout=30)
        self.place = graph.client(PlaceObject, "sim/place_object", timeout=30)

    def run(self, cases: list[Case], max_force: float) -> list[dict]:
        rows = []
        for c in cases:
            if c.obj is None:
                req = PlaceObject.Request(object="", zone=ZONE)
            else:
                req = PlaceObject.Request(object=c.obj, zone=ZONE, dx=c.dx, dy=c.dy, dyaw=c.dyaw)
            placed = self.g.call(self.place, req)
            assert placed.success, placed.message
            self.wrenches.clear()
            self.states.clear()
            res, _ = self.g.run_action(self.glance,
                                       ExecuteGlance.Goal(zone=ZONE, x=c.x, phi=c.phi), 60)
            self.g.spin_until(lambda: any(s.state in (GlanceState.DONE, GlanceState.FAILED)
                                          for s in self.states), 5, "the glance's last state")
            rows.append({**asdict(c), **self._measure(res, max_force)})
        return rows

    def _measure(self, res, max_force: float) -> dict:
        t_down = next((to_seconds(s.header.stamp) for s in self.states
                       if s.state == GlanceState.GO_DOWN), None)
        t_up = next((to_seconds(s.header.stamp) for s in self.states
                     if s.state == GlanceState.GO_UP), None)
        contact_t, stream_peak = None, 0.0
        if t_down is not None:
            down = [(t, f) for t, f in self.wrenches if t >= t_down]
            if down:
                f_free = down[0][1]
                for t, f in down:
                    c = float(np.linalg.norm(f - f_free))
                    stream_peak = max(stream_peak, c)
                    if contact_t is None and c > CONTACT_N and (t_up is None or t <= t_up):
                        contact_t = t
        to_stop = None if contact_t is None or t_up is None else t_up - contact_t
        return {"outcome": OUTCOME.get(res.outcome, str(res.outcome)), "message": res.message,
                "peak_force": float(res.peak_force), "stream_peak": stream_peak,
                "overload": float(res.peak_force) > 1.2 * max_force,
                "contact_to_stop": to_stop, "wall_time": float(res.wall_time)}


def summarize(rows: list[dict], max_force: float) -> dict:
    """The figures docs/reliability.md quotes."""
    by_outcome: dict[str, int] = {}
    for r in rows:
        by_outcome[r["outcome"]] = by_outcome.get(r["outcome"], 0) + 1
    stops = sorted(r["contact_to_stop"] for r in rows if r["contact_to_stop"] is not None)
    housing = [r for r in rows if r["outcome"] in ("HIGH_FORCE", "DEVIATION", "STALLED")]
    peaks = [r["peak_force"] for r in rows]
    return {
        "glances": len(rows), "by_outcome": by_outcome,
        "overloads": sum(r["overload"] for r in rows),
        "overload_limit_n": 1.2 * max_force,
        "worst_peak_n": max(peaks) if peaks else 0.0,
        "housing_contacts_caught": len(housing),
        "obstacle_glances": sum(r["kind"] == "obstacle" for r in rows),
        "obstacle_success": sum(r["kind"] == "obstacle" and r["outcome"] == "SUCCESS"
                                for r in rows),
        "contact_to_stop_s": ({"median": statistics.median(stops), "max": stops[-1],
                               "p95": stops[min(len(stops) - 1, int(0.95 * len(stops)))]}
                              if stops else None),
    }


def temp_dir() -> Path:
    return Path(tempfile.mkdtemp(prefix="haptic_adversarial_"))
