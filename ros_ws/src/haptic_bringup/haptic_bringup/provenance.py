"""What shapes a recorded dataset: the collector's version, the versions of MuJoCo, NumPy and
Python, the commit, and the content hashes of the description, zones, world and controller
configs. Every parts directory and dataset keeps it; shards and Ray nodes must agree on it."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

VERSION = "ham_agent collect_dataset 1"
SOURCES = {  # files whose content defines the data (hashed into the metadata)
    "haptic_description": ["description/lwr4_myrmex.xml", "config/robot.yaml"],
    "haptic_common": ["config/zones.yaml"],
    "haptic_sim": ["config/world.yaml", "config/sim.yaml"],
    "haptic_glance_controller": ["config/cartesian_impedance_controller.yaml",
                                 "config/glance_controller.yaml"],
    "haptic_bringup": ["graphs/glance.yaml"],
}


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def provenance() -> dict:
    """Versions and content hashes of everything that shapes the recorded data."""
    import mujoco
    import numpy as np

    from .graph_spec import share_dir

    files = {}
    for pkg, rels in SOURCES.items():
        for rel in rels:
            p = share_dir(pkg) / rel
            files[f"{pkg}/{rel}"] = _sha(p) if p.is_file() else "missing"
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).resolve().parent, timeout=5).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit = ""
    return {"collector": VERSION, "git_commit": commit or "unknown",
            "mujoco": mujoco.__version__, "numpy": np.__version__, "python": sys.version.split()[0],
            "source_sha256": files}


def provenance_diff(a: dict, b: dict) -> list[str]:
    """'key: A != B' for every provenance entry that differs (source files by their path)."""
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += [f"{f}: {va.get(f)} != {vb.get(f)}" for f in sorted(set(va) | set(vb))
                    if va.get(f) != vb.get(f)]
        elif va != vb:
            out.append(f"{key}: {va} != {vb}")
    return out
