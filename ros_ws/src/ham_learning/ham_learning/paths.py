"""Where the shipped models and the training config live: the installed share directory, else
the source."""

from __future__ import annotations

from pathlib import Path

from haptic_common.paths import share_dir


def share_path(*parts: str) -> Path:
    return share_dir("ham_learning", __file__).joinpath(*parts)


def default_models_dir() -> Path:
    return share_path("models")


def default_train_config_path() -> Path:
    """The training hyper-parameters: config/ham.yaml."""
    return share_path("config", "ham.yaml")


def model_name(glances: int, random_policy: bool) -> str:
    """The shipped file name of a model: ham_gNN.pt (learned policy) or random_gNN.pt."""
    return f"{'random' if random_policy else 'ham'}_g{glances:02d}.pt"


def metrics_path(ckpt: Path) -> Path:
    """The metrics file beside a model checkpoint."""
    return ckpt.with_suffix(".metrics.json")
