"""The haptic-glance task as Gymnasium / ap_gym environments (`import ham_agent.envs`).

    import gymnasium as gym, ham_agent.envs
    env = gym.make("HapticGlance-v0", glances=4)                 # cached dataset
    vec = gym.make_vec("HapticGlance-v0", num_envs=256, vectorization_mode="vector_entry_point")
    live = gym.make("HapticGlance-v0", backend="live", zone="zone_1")   # the running graph

`docs/environment.md` says more.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

ENV_ID = "HapticGlance-v0"


def make_env(backend: str = "cached", **kwargs: Any) -> gym.Env:
    """`cached` (the shipped dataset) or `live` (glances through the running graph)."""
    if backend == "cached":
        from ham_learning.envs.cached import HapticGlanceEnv

        return HapticGlanceEnv(**kwargs)
    if backend == "live":
        from .live import LiveHapticGlanceEnv

        return LiveHapticGlanceEnv(**kwargs)
    raise ValueError(f"unknown backend {backend!r}: 'cached' or 'live'")


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> gym.vector.VectorEnv:
    from ham_learning.envs.cached import HapticGlanceVectorEnv

    kwargs.pop("backend", None)
    return HapticGlanceVectorEnv(num_envs=num_envs, **kwargs)


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point=make_env, vector_entry_point=make_vector_env,
                 disable_env_checker=False)
