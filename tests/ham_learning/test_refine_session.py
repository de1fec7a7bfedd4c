"""The refinement session (ham_learning.refine.RefineSession) over episode runners, no ROS: one
stack running the episodes one by one, several stacks running each update's episodes in any
order on copies of the model, and today's one-by-one loop all end at the same weights and the
same figures; a record of another model is refused."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from ham_learning.model import HAM, HamConfig
from ham_learning.refine import (
    LiveRefiner,
    RefineConfig,
    RefineSession,
    greedy_answer,
    policy_episode,
)
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.dataset import load_dataset
from haptic_dataset.lookup import GlanceTable
from haptic_dataset.synthetic import make_synthetic

GLANCES, BUDGET, BATCH = 2, 20, 4  # 10 episodes: updates after 4 and 8, 2 episodes left over


@pytest.fixture(scope="module")
def table(tmp_path_factory) -> GlanceTable:
    return GlanceTable(load_dataset(make_synthetic(tmp_path_factory.mktemp("ds") / "s.h5")))


def _glance(table: GlanceTable, obj: int):
    def glance(x: float, phi: float) -> np.ndarray:
        pose = torch.tensor([[x, phi / PHI_LIMIT]], dtype=torch.float32)
        return table(torch.tensor([obj]), pose[:, 0], pose[:, 1]).numpy()[0]
    return glance


class OneStack:
    """The agent's way: each item in turn, on the learner's own model."""

    def __init__(self, table: GlanceTable) -> None:
        self.table, self.calls = table, 0

    def episodes(self, model, jobs, done):
        self.calls += 1
        out = []
        for i, job in enumerate(jobs):
            out.append(policy_episode(model, _glance(self.table, job.placement.obj), job.noise))
            done(i)
        return out

    def answers(self, model, placements, glances, done):
        out = []
        for i, p in enumerate(placements):
            out.append(greedy_answer(model, _glance(self.table, p.obj), glances))
            done(i, out[-1])
        return out


class ManyStacks(OneStack):
    """Stacks elsewhere: each gets a copy of the weights, the items dealt round-robin and
    finishing in reverse order."""

    def __init__(self, table: GlanceTable, n: int) -> None:
        super().__init__(table)
        self.n = n

    def episodes(self, model, jobs, done):
        copies = [copy.deepcopy(model) for _ in range(self.n)]
        out: list = [None] * len(jobs)
        for i in reversed(range(len(jobs))):
            job = jobs[i]
            out[i] = policy_episode(copies[i % self.n], _glance(self.table, job.placement.obj),
                                    job.noise)
            done(i)
        return out

    def answers(self, model, placements, glances, done):
        copies = [copy.deepcopy(model) for _ in range(self.n)]
        out: list = [None] * len(placements)
        for i in reversed(range(len(placements))):
            out[i] = greedy_answer(copies[i % self.n], _glance(self.table, placements[i].obj),
                                   glances)
            done(i, out[i])
        return out


def _session(seed: int = 5) -> RefineSession:
    torch.manual_seed(0)
    return RefineSession(HAM(HamConfig()), 4, GLANCES, BUDGET, RefineConfig(batch=BATCH),
                         jitter_xy=0.01, jitter_yaw=math.radians(5), seed=seed,
                         eval_presentations=2, validation_presentations=2, validate_every=1)


def _run(runner) -> tuple[RefineSession, list, list]:
    s, kept, phases = _session(), [], []
    s.run(runner, lambda m, u: kept.append(u), lambda p, _a: phases.append(p))
    return s, kept, phases


def test_the_result_is_the_same_for_any_number_of_stacks(table) -> None:
    one, kept1, phases1 = _run(OneStack(table))
    r = one.result
    assert (r.episodes, r.glances_used, r.updates) == (10, 20, 2)
    assert r.validation_glances == 3 * 8 * GLANCES  # at updates 0, 1 and 2
    assert phases1.count("refine") == 10 and phases1.count("validate") == 3 * 8
    for n in (2, 3):
        many, kept, phases = _run(ManyStacks(table, n))
        for a, b in zip(one.model.state_dict().values(), many.model.state_dict().values(),
                        strict=True):
            assert torch.equal(a, b)
        assert many.result == one.result and kept == kept1 and phases == phases1
    assert any(not torch.equal(a, b) for a, b in zip(
        one.model.state_dict().values(), _session().model.state_dict().values(),
        strict=True)) or r.served_updates == 0  # it learned something, or served the start


def test_one_stack_is_the_one_by_one_loop(table) -> None:
    """Without validation and evaluation: exactly the loop the agent ran before (placement,
    then the episode's own draws, one episode after another)."""
    s = RefineSession(_session().model, 4, GLANCES, BUDGET, RefineConfig(batch=BATCH),
                      jitter_xy=0.01, jitter_yaw=math.radians(5), seed=5,
                      eval_presentations=0, validation_presentations=0)
    start = copy.deepcopy(s.model.state_dict())
    s.run(OneStack(table), lambda m, u: None)

    model = HAM(HamConfig())
    model.load_state_dict(start)
    refiner, rng = LiveRefiner(model, RefineConfig(batch=BATCH), seed=5), \
        np.random.default_rng(5)
    for _ in range(BUDGET // GLANCES):
        o = int(rng.integers(4))
        rng.uniform(-0.01, 0.01, 2), rng.uniform(-math.radians(5), math.radians(5))
        ep, _ = refiner.episode(_glance(table, o), o, GLANCES)
        refiner.add(ep, o)
    assert refiner.updates == s.result.updates == 2
    for a, b in zip(model.state_dict().values(), s.model.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_a_record_of_another_model_is_refused(table) -> None:
    torch.manual_seed(1)
    model, other = HAM(HamConfig()), HAM(HamConfig())
    refiner = LiveRefiner(model, RefineConfig(), seed=0)
    noise = refiner.draw_noise(GLANCES)
    record = policy_episode(other, _glance(table, 0), noise)
    with pytest.raises(ValueError, match="not this model's episode"):
        refiner.replay(record, 0, noise)
    ep, _ = refiner.replay(policy_episode(model, _glance(table, 0), noise), 0, noise)
    assert ep.log_pi.requires_grad and ep.poses.shape == (1, GLANCES, 2)
