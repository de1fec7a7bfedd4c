"""HapticGlance-v0 on the cached dataset: the checkers of Gymnasium and ap_gym, and the lookup."""

from __future__ import annotations

import ap_gym
import gymnasium as gym
import ham_agent.envs  # noqa: F401 - registers HapticGlance-v0
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from ham_learning.envs.cached import CachedGlances, HapticGlanceEnv, HapticGlanceVectorEnv
from ham_learning.envs.spaces import NO_GLANCE
from haptic_dataset.lookup import normalise_pressure
from haptic_dataset.paths import default_dataset_path

pytestmark = pytest.mark.skipif(not default_dataset_path().is_file(), reason="no dataset")


@pytest.fixture(scope="module")
def data() -> CachedGlances:
    return CachedGlances()


def test_gymnasium_and_ap_gym_checks_pass(data) -> None:
    check_env(HapticGlanceEnv(glances=3, dataset=data), skip_render_check=True)
    env = ap_gym.make("HapticGlance-v0", glances=3)  # ap_gym's make runs its own checker
    obs, _ = env.reset(seed=1)
    assert obs["outcome"] == NO_GLANCE and obs["time_step"] == -1.0
    for t in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert terminated == (t == 2) and not truncated
        assert reward == pytest.approx(info["base_reward"] - info["prediction"]["loss"])
    env.close()


def test_a_glance_is_the_trainers_nearest_entry(data) -> None:
    env = HapticGlanceVectorEnv(64, glances=2, dataset=data)
    env.reset(seed=3)
    poses = np.random.default_rng(0).uniform(-1, 1, (64, 2)).astype(np.float32)
    poses[:4] = [[-0.625, 0.0], [-0.375, 0.125], [0.875, -0.625], [0.025, 0.025]]  # half-grid
    obs, *_ = env.step({"action": poses, "prediction": np.zeros((64, 4), np.float32)})
    flat = torch.from_numpy(obs["pressure"].reshape(64, -1))
    expected = data.table(torch.from_numpy(env.labels), torch.from_numpy(poses[:, 0]),
                          torch.from_numpy(poses[:, 1]))
    assert torch.allclose(normalise_pressure(flat), expected)
    ix, ip = data.table.indices(torch.from_numpy(poses[:, 0]), torch.from_numpy(poses[:, 1]))
    assert np.array_equal(obs["outcome"], data.outcome[env.labels, ix.numpy(), ip.numpy()])


def test_a_reset_can_take_the_episodes_objects(data) -> None:
    env = HapticGlanceVectorEnv(3, glances=1, dataset=data)
    env.reset(seed=0, options={"labels": [3, 0, 2]})
    assert env.labels.tolist() == [3, 0, 2]
    with pytest.raises(ValueError, match="class indices"):
        env.reset(options={"labels": [4, 0, 0]})


def test_the_vector_env_agrees_with_the_scalar_one(data) -> None:
    rng = np.random.default_rng(7)
    poses = rng.uniform(-1, 1, (6, 2)).astype(np.float32)
    logits = rng.normal(size=(6, 4)).astype(np.float32)
    scalar, vec = HapticGlanceEnv(glances=3, dataset=data), HapticGlanceVectorEnv(1, 3, data)
    scalar.reset(seed=11)
    vec.reset(seed=11)
    for pose, logit in zip(poses, logits, strict=True):
        s = scalar.step({"action": pose, "prediction": logit})
        v = vec.step({"action": pose[None], "prediction": logit[None]})
        for key in ("pressure", "pose", "outcome", "time_step"):
            assert np.array_equal(np.asarray(s[0][key]), v[0][key][0]), key
        assert s[1] == pytest.approx(float(v[1][0]))
        assert s[2] == bool(v[2][0])
        if s[2]:
            scalar.reset()  # the scalar env needs its reset; the vector one
            vec.step({"action": pose[None], "prediction": logit[None]})  # autoresets


def test_episodes_end_after_n_glances_and_restart_on_the_next_step(data) -> None:
    env = gym.make_vec("HapticGlance-v0", num_envs=8, vectorization_mode="vector_entry_point",
                       glances=2)
    env.reset(seed=0)
    act = {"action": np.zeros((8, 2), np.float32), "prediction": np.zeros((8, 4), np.float32)}
    steps = [env.step(act) for _ in range(6)]
    assert [s[2].all() for s in steps] == [False, True, False, False, True, False]
    # the step after a termination starts a fresh episode with its empty glance
    assert (steps[2][0]["outcome"] == NO_GLANCE).all()
    assert (steps[5][0]["time_step"] == -1).all() and (steps[3][0]["time_step"] == 0).all()


def test_a_pose_outside_the_space_is_refused_not_clipped(data) -> None:
    env = HapticGlanceEnv(glances=2, dataset=data)
    env.reset(seed=0)
    for bad in ([1.5, 0.0], [0.0, np.nan]):
        with pytest.raises(ValueError, match="glance pose"):
            env.step({"action": np.array(bad, np.float32), "prediction": np.zeros(4)})
    env.step({"action": np.zeros(2, np.float32), "prediction": np.zeros(4)})
    env.step({"action": np.zeros(2, np.float32), "prediction": np.zeros(4)})
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"action": np.zeros(2, np.float32), "prediction": np.zeros(4)})
    with pytest.raises(ValueError, match="backend"):
        gym.make("HapticGlance-v0", backend="nope")
