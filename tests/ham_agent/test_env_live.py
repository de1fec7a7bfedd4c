"""`HapticGlance-v0`'s live backend against the real robot stack (sim lockstep + controllers)."""

from __future__ import annotations

import dataclasses
import threading
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from ham_agent.envs import ENV_ID
from ham_agent.envs.live import LiveHapticGlanceEnv
from ham_learning.envs.cached import HapticGlanceEnv
from haptic_msgs.action import ExecuteGlance
from std_srvs.srv import Trigger

R = ExecuteGlance.Result
CENTRE = np.zeros(2, np.float32)


def start_stack(g) -> None:
    """The three processes of the dataset's recording graph."""
    g.start_glance_stack()


def _step(env, pose: np.ndarray):
    return env.step({"action": pose, "prediction": np.zeros(len(env.class_names), np.float32)})


def _cuboid_seed(cached: HapticGlanceEnv) -> int:
    """A seed whose episode object is the cuboid (both backends draw alike)."""
    cuboid = cached.class_names.index("cuboid")
    for seed in range(100):
        cached.reset(seed=seed)
        if cached.vec.labels[0] == cuboid:
            return seed
    raise AssertionError("no seed in 0..99 draws the cuboid")


def test_live_env_checks_and_glances_like_the_cached_one(ros_graph):
    start_stack(ros_graph)
    env = LiveHapticGlanceEnv(glances=2, domain_id=ros_graph.domain_id, connect_timeout=30.0)
    try:
        cached = HapticGlanceEnv(glances=2)
        assert env.class_names == cached.class_names
        assert env.observation_space == cached.observation_space
        assert env.action_space == cached.action_space
        # A real glance is not bit-reproducible: the same pose after the same seeded reset gave
        # a max taxel difference of 0.24 (correlation 0.996), so the env is declared
        # nondeterministic for check_env (which then skips its step-determinism check only).
        env.spec = dataclasses.replace(gym.spec(ENV_ID), nondeterministic=True, kwargs={
            "backend": "live", "glances": 2, "domain_id": ros_graph.domain_id})
        check_env(env, skip_render_check=True, skip_close_check=True)

        seed = _cuboid_seed(cached)
        obs, info = env.reset(seed=seed)
        c_obs, _ = cached.reset(seed=seed)
        assert info == {} and obs["outcome"] == c_obs["outcome"]
        for k in obs:
            np.testing.assert_array_equal(obs[k], c_obs[k])
        for t in (1, 2):
            obs, reward, term, trunc, info = _step(env, CENTRE)
            c_obs, c_reward, c_term, c_trunc, c_info = _step(cached, CENTRE)
            assert info["prediction"]["target"] == c_info["prediction"]["target"] == \
                env.class_names.index("cuboid")
            assert isinstance(info["prediction"]["target"], np.int64)
            assert (term, trunc) == (c_term, c_trunc) == (t == 2, False)
            assert reward == pytest.approx(c_reward)
            for k in obs:
                assert type(obs[k]) is type(c_obs[k]), k
                assert np.shape(obs[k]) == np.shape(c_obs[k]), k
                assert np.asarray(obs[k]).dtype == np.asarray(c_obs[k]).dtype, k
            assert obs["outcome"] == c_obs["outcome"] == R.SUCCESS
            assert obs["pressure"].max() > 0.25
            np.testing.assert_array_equal(obs["pose"], CENTRE)
            assert obs["time_step"] == c_obs["time_step"]
            # Recorded by this same graph: the same imprint as the dataset's. The cuboid's top
            # fills the pad (a near-uniform image, so correlation only sees the slight tilt):
            # measured over 22 centre glances, contact mask IoU 1.0, correlation 0.97..0.999,
            # once 0.70 (a glance repeating the previous pose pressed ~3x harder).
            live, rec = obs["pressure"] > 0.05, c_obs["pressure"] > 0.05
            iou = (live & rec).sum() / (live | rec).sum()
            corr = np.corrcoef(obs["pressure"].ravel(), c_obs["pressure"].ravel())[0, 1]
            assert iou > 0.9 and corr > 0.5, (t, iou, corr, obs["pressure"].mean())
        with pytest.raises(RuntimeError, match="reset"):
            _step(env, CENTRE)
        env.reset(seed=seed)
        with pytest.raises(ValueError):
            _step(env, np.array([1.5, 0.0], np.float32))  # refused before any motion
    finally:
        env.close()
        env.close()  # idempotent


def test_live_env_operator_placement_waits_for_the_confirm_service(ros_graph, capsys):
    start_stack(ros_graph)
    env = LiveHapticGlanceEnv(glances=1, placement="operator", domain_id=ros_graph.domain_id,
                              connect_timeout=30.0)
    try:
        result: dict = {}
        thread = threading.Thread(target=lambda: result.update(
            reset=env.reset(options={"object": "cuboid"})), daemon=True)
        thread.start()
        client = ros_graph.client(Trigger, "operator/confirm")
        asked = ""  # confirm only once asked: a confirmation before the prompt is not one
        deadline = time.monotonic() + 20
        while "OPERATOR: place the cuboid" not in asked and time.monotonic() < deadline:
            asked += capsys.readouterr().out
            time.sleep(0.05)
        assert "OPERATOR: place the cuboid" in asked
        assert thread.is_alive()  # waiting for the operator
        assert ros_graph.call(client, Trigger.Request()).success
        thread.join(timeout=10)
        assert "reset" in result
        obs, _, term, _, info = _step(env, CENTRE)  # on whatever the sim has in the zone
        assert term and info["prediction"]["target"] == env.class_names.index("cuboid")
        assert obs["outcome"] in (R.SUCCESS, R.HIGH_FORCE, R.DEVIATION, R.NO_CONTACT, R.TIMEOUT,
                                  R.STALLED)
    finally:
        env.close()


def test_live_env_without_a_graph_fails_clearly_and_quickly(ros_graph):
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match=rf"execute_glance.*domain {ros_graph.domain_id}"):
        LiveHapticGlanceEnv(domain_id=ros_graph.domain_id)
    assert time.monotonic() - t0 < 20.0
