"""The adversarial glance set through the real graph (a seeded 8-glance sample
here; `make reliability` runs the full set and writes the figures docs/reliability.md quotes)."""

from __future__ import annotations

import json
import math
import os

from adversarial import AdversarialRun, glance_set, summarize, world_with_obstacle
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.srv import PlaceObject

MAX_FORCE = 15.0  # glance_controller.yaml max_force
FULL = os.environ.get("HAPTIC_FULL_RELIABILITY") == "1"
# TIMEOUT: a To Pos move held up by the obstacle (below the deviation threshold) ends at
# to_pos_timeout; still a bounded, classified end
FINISHED = {"SUCCESS", "HIGH_FORCE", "DEVIATION", "NO_CONTACT", "STALLED", "TIMEOUT"}


def test_adversarial_glances_end_defined_and_the_next_glance_works(ros_graph, tmp_path):
    world = world_with_obstacle(tmp_path)
    ros_graph.start_glance_stack(sim_parameters={"world_file": str(world)})
    run = AdversarialRun(ros_graph)
    cases = glance_set(int(os.environ.get("HAPTIC_ADVERSARIAL_GLANCES", 100)) if FULL else 8,
                       seed=14)
    assert {c.kind for c in cases} == {"random", "offset", "empty", "obstacle"}
    rows = run.run(cases, MAX_FORCE)
    summary = summarize(rows, MAX_FORCE)
    print(json.dumps(summary, indent=1))
    out = os.environ.get("HAPTIC_RELIABILITY_OUT")
    if out:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, "adversarial.json"), "w") as f:
            json.dump({"summary": summary, "glances": rows}, f, indent=1)
    for r in rows:  # nothing hangs, nothing fails: every glance ran to a classified end
        assert r["outcome"] in FINISHED, r
        assert r["contact_to_stop"] is None or r["contact_to_stop"] >= 0.0, r
        if r["kind"] == "empty" and abs(r["phi"]) < 0.1 * math.pi:  # a level pad on the bare
            assert r["outcome"] in ("SUCCESS", "NO_CONTACT"), r  # table (tilted: the rim first)
    # the stack is still good: a plain glance on the cuboid top succeeds
    assert ros_graph.call(run.place, PlaceObject.Request(object="cuboid", zone="zone_1")).success
    res, _ = ros_graph.run_action(run.glance, ExecuteGlance.Goal(zone="zone_1", x=0.0, phi=0.0),
                                  60)
    assert res.outcome == ExecuteGlance.Result.SUCCESS, res.message
