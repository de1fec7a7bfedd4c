"""The contact force stays within 1.2 x max_force, read at the physics rate, on
the poses that overloaded the pad before the housing stop (8 of them here; `make reliability`
runs all 45 and a random sample of the grid, and writes the figures docs/reliability.md quotes)."""

from __future__ import annotations

import json
import os

import numpy as np
from force_bound import HARD_POSES, PHI_STEP, ForceProbe, random_poses
from haptic_glance_controller.glance_machine import DEFAULTS, Outcome

BOUND = 1.2 * DEFAULTS["max_force"]
FULL = os.environ.get("HAPTIC_FULL_RELIABILITY") == "1"
# the worst eight before the fix (1 kHz: 20-38 N), the prism's 19 N rim impact among them
WORST = (("house", 0.9, -20), ("house", 0.9, -19), ("house", 0.95, -14),
         ("half_cylinder", -0.8, 15), ("half_cylinder", -0.8, 11), ("cuboid", -0.9, 18),
         ("house", -0.95, 12), ("prism", -0.7, 1))


def test_peak_force_at_1khz_stays_within_the_bound_on_the_hard_poses() -> None:
    probe = ForceProbe()
    poses = [(o, x, k * PHI_STEP) for o, x, k in (HARD_POSES if FULL else WORST)]
    if FULL:
        poses += random_poses(int(os.environ.get("HAPTIC_FORCE_POSES", 600)), seed=14)
    rows = []
    for obj, x, phi in poses:
        g = probe.glance(obj, x, phi)
        rows.append({"object": obj, "x": x, "phi": phi, "outcome": g.result.outcome.name,
                     "message": g.result.message, "peak_1khz": g.peak_1khz,
                     "peak_125hz": g.result.peak_force, "sim_time": g.sim_time})
    peaks = np.array([r["peak_1khz"] for r in rows])
    summary = {"glances": len(rows), "over_bound": int((peaks > BOUND).sum()),
               "max_1khz": float(peaks.max()), "p99_1khz": float(np.percentile(peaks, 99)),
               "housing_stops": sum(r["message"].startswith("housing contact") for r in rows),
               "mean_sim_time": float(np.mean([r["sim_time"] for r in rows]))}
    print(json.dumps(summary, indent=1))
    out = os.environ.get("HAPTIC_RELIABILITY_OUT")
    if out:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, "force_bound.json"), "w") as f:
            json.dump({"summary": summary, "glances": rows}, f, indent=1)
    over = [r for r in rows if r["peak_1khz"] > BOUND]
    assert not over, over
    # the hard poses end as touches that stopped (most at the housing), none as a timeout
    assert all(Outcome[r["outcome"]] in (Outcome.SUCCESS, Outcome.HIGH_FORCE, Outcome.DEVIATION,
                                         Outcome.NO_CONTACT, Outcome.STALLED) for r in rows)
    assert summary["housing_stops"] >= len(WORST) // 2
