"""HAM trained through HapticGlance-v0 (the env serves the glances), and RecurrentPPO on it."""

from __future__ import annotations

import pytest
import torch
from ham_learning.envs.cached import CachedGlances, HapticGlanceVectorEnv
from ham_learning.envs.ham_env_training import EnvSensor, env_trainer
from ham_learning.model import HamConfig
from ham_learning.rollouts import evaluate_policy
from ham_learning.train_config import TrainConfig
from ham_learning.trainer import Trainer
from haptic_dataset.paths import default_dataset_path

pytestmark = pytest.mark.skipif(not default_dataset_path().is_file(), reason="no dataset")


@pytest.fixture(scope="module")
def data() -> CachedGlances:
    return CachedGlances()


def test_training_through_the_env_is_direct_training_step_for_step(data) -> None:
    tc = TrainConfig(glances=3, batch_size=16, seed=5)
    direct = Trainer(data.table, HamConfig(), tc)
    via_env = env_trainer(HapticGlanceVectorEnv(16, 3, data), HamConfig(), tc)
    for _ in range(30):
        a, b = direct.step(), via_env.step()
        assert a == b  # losses, bit for bit
    for p, q in zip(direct.model.parameters(), via_env.model.parameters(), strict=True):
        assert torch.equal(p, q)


def test_env_labels_come_from_the_seeded_reset(data) -> None:
    env = HapticGlanceVectorEnv(32, 2, data)
    sensor = EnvSensor(env, labels="env", seed=9)
    offered = torch.zeros(32, dtype=torch.long)
    first = sensor.begin(offered)
    assert torch.equal(first, torch.from_numpy(env.labels)) and len(set(first.tolist())) > 1
    again = EnvSensor(HapticGlanceVectorEnv(32, 2, data), labels="env", seed=9)
    assert torch.equal(again.begin(offered), first)
    pose = torch.zeros(32, 2)
    for _ in range(2):
        p = sensor(first, pose)
        assert p.shape == (32, 256) and torch.equal(p, data.table(first, pose[:, 0], pose[:, 1]))
    with pytest.raises(RuntimeError, match="glance 3"):
        sensor(first, pose)


def test_mismatched_env_and_training_sizes_are_refused(data) -> None:
    with pytest.raises(ValueError, match="8 x 2 glances"):
        env_trainer(HapticGlanceVectorEnv(8, 2, data), HamConfig(),
                    TrainConfig(glances=2, batch_size=16))


def test_ham_trained_through_the_env_beats_chance(data) -> None:
    # measured: 0.90 after 2 glances (0.70 after one) at 300 steps of 32 episodes
    tc = TrainConfig(glances=2, batch_size=32, seed=0)
    trainer = env_trainer(HapticGlanceVectorEnv(32, 2, data), HamConfig(), tc, labels="env")
    for _ in range(250):
        trainer.step()
    ev = evaluate_policy(trainer.model, data.table, 2, False, 64, 20)
    assert ev["accuracy"] > 0.7, ev


def test_recurrent_ppo_trains_and_evaluates(data) -> None:
    pytest.importorskip("sb3_contrib")
    from ham_learning.envs.baseline_sb3 import train

    m = train(glances=2, timesteps=300, seed=0, n_envs=4, eval_episodes=20, data=data)
    acc = m["eval"]["accuracy_by_glance"]
    assert len(acc) == 2 and all(0.0 <= a <= 1.0 for a in acc)
    assert m["timesteps"] >= 300 and m["train_seconds"] > 0
