"""Locate the package's data files (robot description, world config).

Installed (colcon) runs find them in the ament share directory; source-tree runs (unit tests,
scripts without a build) fall back to the directories next to this package.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE = "haptic_sim"


def share_dir() -> Path:
    """Return the directory that holds ``description/`` and ``config/``."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(PACKAGE))
        if (share / "config").is_dir():
            return share
    except (ImportError, LookupError, ValueError, OSError):  # not installed / no ament env
        pass
    return Path(__file__).resolve().parent.parent


def description_path(name: str = "lwr4_myrmex.xml") -> Path:
    """Path of a robot description file (MJCF)."""
    return share_dir() / "description" / name


def config_path(name: str = "world.yaml") -> Path:
    """Path of a config file; ``world.yaml`` is the default world."""
    return share_dir() / "config" / name
