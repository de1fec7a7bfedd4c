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
