"""Find a package's installed data files (ament share directory), else its source tree.

Installed (colcon) runs read the share directory; source-tree runs (unit tests, scripts without
a build) fall back to the package directory next to the Python package.
"""

from __future__ import annotations

from pathlib import Path


def share_dir(package: str, source_anchor: str | Path, marker: str = "config") -> Path:
    """The share directory of `package` if installed (and holding `marker`), else the source
    package directory: the parent of the Python package that `source_anchor` (a module's
    __file__) lives in."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(package))
        if (share / marker).is_dir():
            return share
    except (ImportError, LookupError, ValueError, OSError):  # not installed / no ament env
        pass
    return Path(source_anchor).resolve().parent.parent


def config_path(name: str) -> Path:
    """A file in haptic_common's config/ directory."""
    return share_dir("haptic_common", __file__) / "config" / name
