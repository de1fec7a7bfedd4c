"""The robot's constants (config/robot.yaml): joints, home, frames, impedance gains and limits.

Every package reads the robot from here, so the simulator, the controllers and a hardware
driver agree on joint names and order, the default gains and the gains a driver must refuse.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from haptic_common.paths import share_dir
from haptic_common.validation import finite_vector

PACKAGE = "haptic_description"


def package_dir() -> Path:
    return share_dir(PACKAGE, __file__)


def description_path(name: str = "lwr4_myrmex.xml") -> Path:
    """Path of a robot description file (MJCF)."""
    return package_dir() / "description" / name


def config_path(name: str = "robot.yaml") -> Path:
    return package_dir() / "config" / name


@dataclass(frozen=True)
class Impedance:
    """Default joint-impedance gains and the gains a driver accepts at most."""

    stiffness: tuple[float, ...]
    damping: tuple[float, ...]
    max_stiffness: tuple[float, ...]
    max_damping: tuple[float, ...]

    def as_dict(self) -> dict[str, list[float]]:
        return {k: list(getattr(self, k))
                for k in ("stiffness", "damping", "max_stiffness", "max_damping")}


@dataclass(frozen=True)
class RobotConfig:
    path: Path
    raw: dict[str, Any]
    joints: tuple[str, ...]
    home: np.ndarray
    impedance: Impedance

    @classmethod
    def load(cls, path: str | Path | None = None) -> RobotConfig:
        """Read and check a robot file (default: this package's config/robot.yaml)."""
        path = Path(path) if path else config_path()
        with open(path, encoding="utf-8") as f:
            raw = yaml.safe_load(f)
        try:
            r, imp = raw["robot"], raw["impedance"]
            joints = tuple(str(j) for j in r["joints"])
            n = len(joints)
            if n == 0 or len(set(joints)) != n or len(r["actuators"]) != n:
                raise ValueError("joints must be unique and as many as actuators")
            gains = {k: finite_vector(k, imp[k], n)
                     for k in ("stiffness", "damping", "max_stiffness", "max_damping")}
            for k in ("stiffness", "damping"):
                if (gains[k] < 0).any() or (gains[k] > gains[f"max_{k}"]).any():
                    raise ValueError(f"{k} must be in [0, max_{k}]")
            home = finite_vector("home", r["home"], n)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: bad robot file: {exc}") from exc
        impedance = Impedance(**{k: tuple(v.tolist()) for k, v in gains.items()})
        return cls(path, raw, joints, home, impedance)

    @property
    def robot(self) -> dict[str, Any]:
        return self.raw["robot"]

    def description_file(self) -> Path:
        return description_path(self.robot["description"])


@lru_cache(maxsize=1)
def default_robot() -> RobotConfig:
    """The installed robot (read once per process)."""
    return RobotConfig.load()
