"""The training configuration of one HAM: config/ham.yaml's `training` block, checked, and
the keys a per-model entry may override."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from .arithmetic import SETTINGS as MATMUL_SETTINGS
from .augment import MAX_YAW_DEG, TactileAugment
from .model import GRADIENT_MODES
from .paths import default_train_config_path, model_name


@dataclass(frozen=True)
class TrainConfig:
    glances: int = 10
    steps: int = 5000
    batch_size: int = 64
    optimizer: str = "adam"
    lr: float = 1e-3
    momentum: float = 0.9
    lr_decay: float = 0.97
    lr_decay_steps: int = 200
    lr_min: float = 1e-6
    reinforce_weight: float = 1.0
    baseline_weight: float = 1.0
    loss_reduction: str = "sum"
    random_policy: bool = False
    eval_every: int = 250
    eval_batches: int = 100
    threads: int = 1
    gradient: str = "last_glance"
    matmul: str = "auto"  # auto | float32 | bfloat16: ham_learning.arithmetic
    seed: int = 0
    # tactile augmentation (ham_learning.augment, the simulator's `noise` defects): off at 0
    noise_tactile_std: float = 0.0
    noise_dead_taxels: int = 0
    noise_gain_std: float = 0.0
    # placement jitter along the zone's x axis (x units: 0.1 = 1 cm at half_width 0.1 m): each
    # episode's glances read the grid at x + d, d ~ U(-jitter_x, jitter_x) drawn once per
    # episode, as if its object lay off-centre
    jitter_x: float = 0.0
    # placement yaw (deg): each episode's object turned by U(-jitter_yaw_deg, jitter_yaw_deg),
    # its images made from the grid's by ham_learning.augment.yaw_images
    jitter_yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        for f in ("glances", "steps", "batch_size", "lr_decay_steps", "eval_every",
                  "eval_batches", "threads"):
            if int(getattr(self, f)) < 1:
                raise ValueError(f"training.{f} must be >= 1, got {getattr(self, f)}")
        if self.optimizer not in ("sgd", "adam", "rmsprop"):
            raise ValueError(f"training.optimizer must be sgd, adam or rmsprop, "
                             f"got {self.optimizer!r}")
        if self.loss_reduction not in ("sum", "mean"):
            raise ValueError(f"training.loss_reduction must be sum or mean, "
                             f"got {self.loss_reduction!r}")
        if self.gradient not in GRADIENT_MODES:
            raise ValueError(f"training.gradient must be {' or '.join(GRADIENT_MODES)}, "
                             f"got {self.gradient!r}")
        if self.matmul not in MATMUL_SETTINGS:
            raise ValueError(f"training.matmul must be {', '.join(MATMUL_SETTINGS)}, "
                             f"got {self.matmul!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"training.lr must be > 0, got {self.lr}")
        self.augment()  # validates the noise_* fields
        if not (math.isfinite(self.jitter_x) and 0.0 <= self.jitter_x <= 0.5):
            raise ValueError(f"training.jitter_x must be in [0, 0.5] (zone x units), got "
                             f"{self.jitter_x}")
        if not (math.isfinite(self.jitter_yaw_deg)
                and 0.0 <= self.jitter_yaw_deg <= MAX_YAW_DEG):
            raise ValueError(f"training.jitter_yaw_deg must be in [0, {MAX_YAW_DEG:g}] deg, "
                             f"got {self.jitter_yaw_deg}")

    def augment(self) -> TactileAugment:
        return TactileAugment(self.noise_tactile_std, self.noise_dead_taxels,
                              self.noise_gain_std)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], **overrides: Any) -> TrainConfig:
        """`training`, then the `per_model` keys of the model it names (its glance count and
        policy), then the `overrides` that are not None (a command line's)."""
        known = {f.name for f in fields(cls)}
        t = dict(cfg.get("training", {}))
        extra = set(t) - known
        if extra:
            raise ValueError(f"unknown training keys {sorted(extra)}")
        given = {k: v for k, v in overrides.items() if v is not None}
        per_model = per_model_keys(cfg, known)
        name = model_name(int(given.get("glances", t.get("glances", cls.glances))),
                          bool(given.get("random_policy", t.get("random_policy", False))))
        t.update(per_model.get(name.removesuffix(".pt"), {}))
        t.update(given)
        return cls(**t)


PER_MODEL_NAME = re.compile(r"(ham|random)_g(0[1-9]|10)")


def per_model_keys(cfg: Mapping[str, Any], known: set[str]) -> dict[str, dict[str, Any]]:
    """ham.yaml's `per_model` section, validated: model name (ham_gNN / random_gNN, as in
    models/) -> the training keys that differ for that model alone."""
    section = cfg.get("per_model") or {}
    if not isinstance(section, Mapping):
        raise ValueError(f"per_model must map model names to training keys, got {section!r}")
    for name, keys in section.items():
        if not PER_MODEL_NAME.fullmatch(str(name)):
            raise ValueError(f"per_model: {name!r} is not a model name (ham_gNN or random_gNN, "
                             f"NN in 01..10)")
        if not isinstance(keys, Mapping):
            raise ValueError(f"per_model.{name} must map training keys to values, got {keys!r}")
        bad = set(keys) - (known - {"glances", "random_policy"})
        if bad:
            raise ValueError(f"per_model.{name}: unknown or fixed training keys {sorted(bad)} "
                             f"(the name fixes glances and random_policy)")
    return {str(k): dict(v) for k, v in section.items()}


def load_config(path: str | Path | None = None) -> dict[str, Any]:
    return yaml.safe_load(Path(path or default_train_config_path()).read_text())
