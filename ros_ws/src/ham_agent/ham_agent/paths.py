"""Where the shipped data live: the package's share directory (installed), else the source."""

from __future__ import annotations

from pathlib import Path

DATASET_FILE = "haptic_glances.h5"


def share_path(*parts: str) -> Path:
    try:
        from ament_index_python.packages import get_package_share_directory

        root = Path(get_package_share_directory("ham_agent"))
    except (ImportError, LookupError):
        root = Path(__file__).resolve().parents[1]
    return root.joinpath(*parts)


def default_dataset_path() -> Path:
    return share_path("data", DATASET_FILE)


def default_models_dir() -> Path:
    return share_path("models")


def model_name(glances: int, random_policy: bool) -> str:
    """The shipped file name of a model: ham_gNN.pt (learned policy) or random_gNN.pt."""
    return f"{'random' if random_policy else 'ham'}_g{glances:02d}.pt"


def metrics_path(ckpt: Path) -> Path:
    """The metrics file beside a model checkpoint."""
    return ckpt.with_suffix(".metrics.json")
