"""HAM trained through `HapticGlance-v0`: the vector env serves the trainer's glances.

    vec = HapticGlanceVectorEnv(num_envs=64, glances=3)
    trainer = env_trainer(vec, HamConfig(), TrainConfig(glances=3, batch_size=64))
    for _ in range(steps):
        trainer.step()

One training step is one batch of `num_envs` episodes: `reset`, then one `env.step` per
glance; the pressure HAM folds in is the step's observation, L1-normalised as the table does
(`lookup.normalise_pressure`). HAM learns from its own reward (the final answer's
correctness), so the prediction it sends with each pose is a placeholder (uniform logits) and
the env's per-step reward is not used.

Labels: `labels="trainer"` (default) gives the env the trainer's own draw, so training through
the env is step for step the direct training of the same seed (tested); `labels="env"` takes
the labels the env draws on reset (its seeded generator): the env is then the whole task.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
from haptic_dataset.lookup import normalise_pressure

from ..model import HamConfig
from ..train_config import TrainConfig
from ..trainer import Trainer
from .cached import HapticGlanceVectorEnv

LabelSource = Literal["trainer", "env"]


class EnvSensor:
    """An `EpisodeSource` for `Trainer`: each batch is a reset of `env`, each glance a step.

    `seed` seeds the env's first reset (later resets continue its generator, as Gymnasium
    does), so env-drawn labels are reproducible too.
    """

    def __init__(self, env: HapticGlanceVectorEnv, labels: LabelSource = "trainer",
                 seed: int = 0) -> None:
        if labels not in ("trainer", "env"):
            raise ValueError(f"labels must be 'trainer' or 'env', got {labels!r}")
        self.env, self.mode, self.seed = env, labels, seed
        self._seeded = False
        self._t = env.glances  # no episode open yet
        self._labels = torch.zeros(env.num_envs, dtype=torch.long)
        self._no_prediction = np.zeros((env.num_envs, len(env.class_names)), np.float32)

    def begin(self, labels: torch.Tensor) -> torch.Tensor:
        """Reset the env for a batch; returns its labels (the trainer's or the env's)."""
        if labels.shape != (self.env.num_envs,):
            raise ValueError(f"batch of {labels.shape[0]} episodes, env has "
                             f"{self.env.num_envs}: make num_envs = batch_size")
        # trainer mode: the batch's labels are the trainer's (reset's `labels` option); the env
        # keeps them for the episode: every batch resets, so no autoreset redraws them
        options = {"labels": labels.numpy()} if self.mode == "trainer" else None
        self.env.reset(seed=None if self._seeded else self.seed, options=options)
        self._seeded = True
        self._labels = torch.from_numpy(self.env.labels.copy())
        self._t = 0
        return self._labels

    def __call__(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """One env step at `pose` (B, 2): the glance's pressure (B, 256), L1-normalised."""
        if self._t >= self.env.glances:
            raise RuntimeError(f"glance {self._t + 1} of a {self.env.glances}-glance episode:"
                               " make the env's glances the trainer's")
        if not torch.equal(labels, self._labels):
            raise ValueError("sensor called with labels other than the env's episode labels")
        obs, *_ = self.env.step({"action": pose.detach().numpy(),
                                 "prediction": self._no_prediction})
        self._t += 1
        flat = torch.from_numpy(obs["pressure"]).reshape(pose.shape[0], -1)
        return normalise_pressure(flat)


def env_trainer(env: HapticGlanceVectorEnv, model_cfg: HamConfig, tc: TrainConfig,
                labels: LabelSource = "trainer", seed: int | None = None) -> Trainer:
    """A `Trainer` whose glances come from `env` (its table only scores evaluations)."""
    if env.glances != tc.glances or env.num_envs != tc.batch_size:
        raise ValueError(f"env has {env.num_envs} x {env.glances} glances, training wants "
                         f"{tc.batch_size} x {tc.glances}")
    sensor = EnvSensor(env, labels, tc.seed if seed is None else seed)
    return Trainer(env.data.table, model_cfg, tc, source=sensor)
