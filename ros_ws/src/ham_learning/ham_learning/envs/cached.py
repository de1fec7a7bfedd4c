"""`HapticGlance-v0` on the cached dataset: a glance is a nearest-entry lookup, no robot.

The lookup is the trainer's (`GlanceTable.indices`: nearest grid point, rounded the same way),
so a learner here sees exactly what HAM sees in training. `HapticGlanceVectorEnv` runs many
episodes as arrays (thousands of episodes per second); `HapticGlanceEnv` is one of them. Each
episode draws its object uniformly from the env's seeded generator and lasts `glances` steps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import ap_gym
import gymnasium as gym
import numpy as np
import torch
from haptic_dataset.dataset import GlanceDataset, load_dataset
from haptic_dataset.lookup import GlanceTable
from haptic_dataset.paths import default_dataset_path

from .spaces import (
    ACTION_REGULARISATION,
    NO_GLANCE,
    TAXELS,
    check_pose,
    observation_space,
    pose_space,
    time_step,
)


class CachedGlances:
    """The dataset as arrays for batched lookup: pressure (O, X, P, 16, 16), outcome (O, X, P)."""

    def __init__(self, dataset: GlanceDataset | str | Path | None = None) -> None:
        ds = dataset if isinstance(dataset, GlanceDataset) else load_dataset(
            dataset or default_dataset_path())
        self.table = GlanceTable(ds)
        self.objects = tuple(ds.objects)
        self.pressure = np.ascontiguousarray(ds.pressure, dtype=np.float32)
        self.outcome = np.asarray(ds.outcome, dtype=np.int64)
        if self.pressure.shape[3:] != TAXELS:
            raise ValueError(f"dataset images are {self.pressure.shape[3:]}, expected {TAXELS}")

    def glance(self, labels: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pressure (B, 16, 16), outcome (B,)) of objects `labels` at normalised `poses`."""
        poses = np.ascontiguousarray(poses, dtype=np.float32)  # the trainer rounds in float32
        ix, ip = self.table.indices(torch.from_numpy(poses[:, 0].copy()),
                                    torch.from_numpy(poses[:, 1].copy()))
        ix, ip = ix.numpy(), ip.numpy()
        return self.pressure[labels, ix, ip], self.outcome[labels, ix, ip]


class HapticGlanceVectorEnv(ap_gym.ActiveClassificationVectorEnv):
    """`num_envs` episodes at once on the cached glances."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [],
                                "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, glances: int = 10,
                 dataset: GlanceDataset | CachedGlances | str | Path | None = None) -> None:
        if num_envs < 1 or glances < 1:
            raise ValueError(f"num_envs and glances must be >= 1, got {num_envs}, {glances}")
        self.data = dataset if isinstance(dataset, CachedGlances) else CachedGlances(dataset)
        super().__init__(num_envs, len(self.data.objects), pose_space())
        self.glances = glances
        self.single_observation_space = observation_space()
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              num_envs)
        self.labels = np.zeros(num_envs, dtype=np.int64)
        self.t = np.zeros(num_envs, dtype=np.int64)
        self._done = np.zeros(num_envs, dtype=bool)

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.data.objects

    def _empty_obs(self, n: int) -> dict[str, np.ndarray]:
        return {"pressure": np.zeros((n, *TAXELS), np.float32),
                "pose": np.zeros((n, 2), np.float32),
                "outcome": np.full(n, NO_GLANCE, np.int64),
                "time_step": np.full(n, -1.0, np.float32)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """`options={"labels": [...]}` sets the episodes' objects (class indices), e.g. a
        trainer's own draw; otherwise they come from the env's seeded generator."""
        super().reset(seed=seed)
        self.labels = self.np_random.integers(0, len(self.data.objects), self.num_envs)
        if options and "labels" in options:
            labels = np.asarray(options["labels"], dtype=np.int64)
            if labels.shape != (self.num_envs,) or labels.min() < 0 \
                    or labels.max() >= len(self.data.objects):
                raise ValueError(f"labels must be {self.num_envs} class indices in "
                                 f"[0, {len(self.data.objects)}), got {options['labels']!r}")
            self.labels = labels
        self.t[:] = 0
        self._done[:] = False
        return self._empty_obs(self.num_envs), {}

    def _step(self, action: np.ndarray, prediction: np.ndarray):
        poses = check_pose(action).reshape(self.num_envs, 2)
        restart = self._done.copy()  # NEXT_STEP autoreset: these envs start a new episode
        if restart.any():
            self.labels[restart] = self.np_random.integers(0, len(self.data.objects),
                                                           int(restart.sum()))
            self.t[restart] = 0
        pressure, outcome = self.data.glance(self.labels, poses)
        self.t[~restart] += 1
        obs = {"pressure": pressure, "pose": poses.copy(), "outcome": outcome,
               "time_step": time_step(self.t, self.glances).astype(np.float32)}
        if restart.any():
            empty = self._empty_obs(int(restart.sum()))
            for k in obs:
                obs[k][restart] = empty[k]
        reward = np.where(restart, 0.0, -ACTION_REGULARISATION * np.linalg.norm(poses, axis=-1))
        terminated = ~restart & (self.t >= self.glances)
        truncated = np.zeros(self.num_envs, dtype=bool)
        self._done = terminated | truncated
        return obs, reward, terminated, truncated, {}, self.labels.copy()


class HapticGlanceEnv(ap_gym.ActiveClassificationEnv):
    """One episode at a time on the cached glances (the vector env with one member)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, glances: int = 10,
                 dataset: GlanceDataset | CachedGlances | str | Path | None = None) -> None:
        self.vec = HapticGlanceVectorEnv(1, glances, dataset)
        super().__init__(len(self.vec.data.objects), pose_space())
        self.observation_space = observation_space()
        self.glances = glances

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.vec.class_names

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.vec.np_random = self.np_random  # one generator: the scalar env is its seed's
        obs, info = self.vec.reset(options=options)
        return _first(obs), info

    def _step(self, action: np.ndarray, prediction: np.ndarray):
        if self.vec._done[0]:  # as the live env: an ended episode needs reset(), not a glance
            raise RuntimeError("the episode has ended: call reset() first")
        obs, reward, term, trunc, info, target = self.vec._step(
            np.asarray(action)[None], np.asarray(prediction)[None])
        return (_first(obs), float(reward[0]), bool(term[0]),
                bool(trunc[0]), info, target[0])


def _first(obs: dict[str, np.ndarray]) -> dict[str, Any]:
    """Member 0 of a batched observation, as arrays (a 0-d one for scalars) and an int."""
    return {k: (int(v[0]) if k == "outcome" else np.asarray(v[0])) for k, v in obs.items()}
