"""Locate the simulator's data files (world config, node parameters)."""

from __future__ import annotations

from pathlib import Path

from haptic_common.paths import share_dir

PACKAGE = "haptic_sim"


def config_path(name: str = "world.yaml") -> Path:
    """Path of a config file; ``world.yaml`` is the default world."""
    return share_dir(PACKAGE, __file__) / "config" / name
