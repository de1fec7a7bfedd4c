"""Resumable training: the resume file beside a checkpoint, the run's fingerprint (dataset,
model, training config, torch version) and the check that a resume file or finished model
belongs to the same inputs."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from haptic_dataset.dataset import GlanceDataset

from .checkpoint import (
    atomic_save,
)
from .model import HamConfig
from .train_config import TrainConfig


def dataset_digest(ds: GlanceDataset) -> str:
    return str(ds.metadata.get("content_sha256") or hashlib.sha256(
        ds.pressure.tobytes()).hexdigest())



RESUME_FORMAT = "ham-train-resume"
RESUME_VERSION = 1


class ResumeError(ValueError):
    """A resume file that cannot be used: damaged, or of a run with other inputs."""


class TrainingInterrupted(Exception):
    """Training stopped by a Ctrl-C (or `stop`) between two steps; the resume file (if any)
    holds the state after `step`."""

    def __init__(self, step: int, resume: str | None) -> None:
        super().__init__(step, resume)
        self.step, self.resume = step, resume

    def __str__(self) -> str:
        return f"interrupted at step {self.step}; rerun the same command to resume"


def resume_path(ckpt: Path) -> Path:
    return ckpt.with_suffix(".resume")


ARITHMETIC_FIELDS = ("matmul",)
AUGMENT_FIELDS = ("noise_tactile_std", "noise_dead_taxels", "noise_gain_std", "jitter_x",
                  "jitter_yaw_deg")


def fingerprint(dataset_sha256: str, model_cfg: HamConfig, tc: TrainConfig) -> dict[str, Any]:
    """What a run's result depends on: a resume file or a finished checkpoint is only used
    by a run with the same fingerprint."""
    # augmentation fields at 0 (off) are left out: models trained before they existed match;
    # the matmul dtype is arithmetic, not an input (ham_learning.arithmetic): left out too
    training = {k: v for k, v in asdict(tc).items()
                if k not in ARITHMETIC_FIELDS and not (k in AUGMENT_FIELDS and not v)}
    return {"dataset_sha256": dataset_sha256, "model": model_cfg.to_dict(),
            "training": training, "torch": str(torch.__version__)}


def comparable(fp: Any) -> Any:
    """A stored fingerprint as `fingerprint` makes it now: files written when it still held
    the matmul dtype match a run that differs only in that."""
    if not (isinstance(fp, Mapping) and isinstance(fp.get("training"), Mapping)):
        return fp
    training = {k: v for k, v in fp["training"].items() if k not in ARITHMETIC_FIELDS}
    return {**fp, "training": training}


def differences(old: Any, new: Mapping[str, Any], prefix: str = "") -> list[str]:
    if not isinstance(old, Mapping):
        return [f"{prefix or 'fingerprint'}: {old!r} in the file"]
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "(none)"), new.get(k, "(none)")
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: {a!r} in the file, {b!r} now")
    return out


def load_resume(path: Path, fp: Mapping[str, Any]) -> dict[str, Any]:
    """The resume file at `path`, checked (format, fingerprint `fp`, keys); ResumeError
    naming the file otherwise."""
    hint = "delete it or rerun with --restart"
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # zip/pickle errors of a truncated or foreign file
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        raise ResumeError(f"{path}: not a loadable resume file ({why}); {hint}") from exc
    if not isinstance(blob, dict) or blob.get("format") != RESUME_FORMAT:
        raise ResumeError(f"{path}: not a {RESUME_FORMAT} file; {hint}")
    if blob.get("version") != RESUME_VERSION:
        raise ResumeError(f"{path}: resume file version {blob.get('version')!r} != "
                          f"{RESUME_VERSION}; {hint}")
    diff = differences(comparable(blob.get("fingerprint")), fp)
    if diff:
        raise ResumeError(f"{path}: resume file of a run with other inputs "
                          f"({'; '.join(diff)}); rerun with --restart to discard it")
    st = blob.get("trainer")
    ok = (isinstance(st, dict) and isinstance(st.get("step"), int)
          and 0 < st["step"] < fp["training"]["steps"]
          and all(k in st for k in ("model", "optimizer", "generator", "torch_rng"))
          and isinstance(blob.get("curve"), list)
          and all(isinstance(blob.get(k), float)
                  for k in ("running", "train_seconds", "wall_seconds")))
    if not ok:
        raise ResumeError(f"{path}: resume file malformed; {hint}")
    return blob


def save_resume(path: Path, fp: Mapping[str, Any], state: dict, curve: list,
                 running: float, train_s: float, wall_s: float) -> None:
    atomic_save({"format": RESUME_FORMAT, "version": RESUME_VERSION, "fingerprint": dict(fp),
                 "trainer": state, "curve": curve, "running": float(running),
                 "train_seconds": float(train_s), "wall_seconds": float(wall_s)}, path)
