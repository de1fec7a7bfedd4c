"""Where the shipped dataset and its spec live: the installed share directory, else the source."""

from __future__ import annotations

from pathlib import Path

from haptic_common.paths import share_dir

DATASET_FILE = "haptic_glances.h5"


def share_path(*parts: str) -> Path:
    return share_dir("haptic_dataset", __file__).joinpath(*parts)


def default_dataset_path() -> Path:
    return share_path("data", DATASET_FILE)


def default_spec_path() -> Path:
    """The recording spec (objects, grid, glance parameters): config/dataset.yaml."""
    return share_path("config", "dataset.yaml")
