"""The shipped models identify objects placed a little off (+-1 cm, +-5 deg), as a lab
places them by hand, in the zone they were not trained in.

The glances are real MuJoCo glances in the plain loop (conftest's `plain_arm`: the graph's
simulator, controller core and state machine on its command schedule, without ROS), the
identification the agent node's greedy loop. Placements are the online evaluation's seeded plan
(ham_agent.online_eval.plan). `ham_online_eval --zone zone_2 --jitter 0.01,0.01,5` measures the
same through the graph.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from ham_agent.online_eval import Jitter, plan
from ham_learning.checkpoint import load_checkpoint
from ham_learning.paths import default_models_dir
from haptic_dataset.lookup import PHI_SCALE, normalise_pressure

ZONE = "zone_2"
JITTER = Jitter.parse("0.01,0.01,5")


def _identify(arm, model, objects: list[str], glances: int, p) -> str:
    arm.place(p.obj, p.zone, p.dx, p.dy, p.dyaw)
    with torch.inference_mode():
        state = model.begin(1)
        for _ in range(glances):
            pose, _, _ = model.next_pose(state, greedy=True)
            img = arm.glance(p.zone, float(pose[0, 0]), float(pose[0, 1]) * PHI_SCALE)
            img = np.zeros((16, 16)) if img is None else img
            state = model.step(state, normalise_pressure(
                torch.as_tensor(img, dtype=torch.float32).reshape(1, -1)), pose)
    return objects[int(state.log_probs.argmax())]


@pytest.mark.parametrize(("glances", "presentations", "least"), [(1, 8, 27), (3, 4, 16)])
def test_the_shipped_models_identify_objects_placed_off_in_the_other_zone(
        plain_arm, glances: int, presentations: int, least: int) -> None:
    model, meta = load_checkpoint(default_models_dir() / f"ham_g{glances:02d}.pt")
    objects = list(meta["objects"])
    placements = plan(objects, [glances], 1, presentations, ZONE, JITTER, seed=glances)
    assert max(abs(p.dyaw) for p in placements) > math.radians(4)  # the yaw is in the test
    confusion = np.zeros((4, 4), int)
    for p in placements:
        confusion[objects.index(p.obj), objects.index(_identify(plain_arm, model, objects,
                                                                  glances, p))] += 1
    right = int(np.trace(confusion))
    print(f"{glances} glance(s), {ZONE}, +-1 cm +-5 deg: {right}/{len(placements)} right\n"
          f"{confusion}")
    # measured on these placements: the shipped models 31 of 32 (1 glance), 16 of 16 (3); the
    # models before the placement augmentation (ham.yaml) 19 of 32 and 16 of 16
    assert right >= least, confusion
