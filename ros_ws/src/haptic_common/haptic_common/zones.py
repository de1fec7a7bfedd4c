"""Exploration zones and the glance pose space (paper section 3), without any simulator.

A glance is (zone, x, phi): x in [-1, 1] along the zone's x axis (scaled by its half width),
phi in [-0.3 pi, 0.3 pi] a tilt of the pad about the zone's y axis. These limits define the
pose space the dataset, the HAM's normalisation and the glance controller share, so they live
here once. The zones themselves are data (config/zones.yaml).

Quaternions are (w, x, y, z). Poses are 4x4 homogeneous matrices in the world frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .paths import config_path

X_LIMIT = 1.0  # |x| <= 1: the zone's half width, normalised
PHI_LIMIT = 0.3 * math.pi  # rad: |phi| <= 0.3 pi (paper); also the HAM's phi normalisation


@dataclass(frozen=True)
class Zone:
    """An exploration zone: a frame on the table top; glance x in [-1, 1] spans +-half_width."""

    name: str
    origin: np.ndarray  # (3,) world position of the frame origin (on the table surface)
    yaw: float  # rotation of the zone frame about world z
    half_width: float

    def rotation(self) -> np.ndarray:
        """Zone axes in world coordinates (columns), a rotation about z by ``yaw``."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def transform(self) -> np.ndarray:
        """4x4 homogeneous transform world <- zone."""
        t = np.eye(4)
        t[:3, :3] = self.rotation()
        t[:3, 3] = self.origin
        return t


@dataclass(frozen=True)
class ZoneConfig:
    """Parsed zones file."""

    path: Path
    table_top_height: float
    zones: dict[str, Zone]

    @classmethod
    def load(cls, path: str | Path | None = None) -> ZoneConfig:
        """Read and check a zones file (default: haptic_common's config/zones.yaml)."""
        path = Path(path) if path else config_path("zones.yaml")
        try:
            with open(path, encoding="utf-8") as f:
                raw = yaml.safe_load(f)
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise ValueError(f"{path}: bad zones file: {' '.join(str(exc).split())}") from exc
        return cls.from_dict(raw, path)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], path: Path = Path("<dict>")) -> ZoneConfig:
        if not isinstance(raw, Mapping):
            raise ValueError(f"{path}: bad zones file: expected a mapping with "
                             f"'table_top_height' and 'zones', got {type(raw).__name__}")
        try:
            top = float(raw["table_top_height"])
            zones = {}
            for name, z in dict(raw["zones"]).items():
                x, y = (float(v) for v in z["origin"])
                hw, yaw = float(z["half_width"]), float(z["yaw"])
                if not all(map(math.isfinite, (x, y, hw, yaw, top))) or hw <= 0.0:
                    raise ValueError(f"zone {name!r} needs finite values and half_width > 0")
                zones[str(name)] = Zone(str(name), np.array([x, y, top]), yaw, hw)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: bad zones file: {exc!r}") from exc
        if not zones:
            raise ValueError(f"{path}: needs at least one zone")
        return cls(path, top, zones)


def validate_glance(zones: Mapping[str, Zone], zone: str, x: float, phi: float) -> str | None:
    """Why (zone, x, phi) is not a glance of the pose space, or None."""
    if zone not in zones:
        return f"unknown zone {zone!r}; known: {sorted(zones)}"
    try:
        xf, pf = float(x), float(phi)
    except (TypeError, ValueError):
        return f"x and phi must be numbers, got {x!r}, {phi!r}"
    if not (math.isfinite(xf) and math.isfinite(pf)):
        return f"x and phi must be finite, got x={xf}, phi={pf}"
    if abs(xf) > X_LIMIT:
        return f"x={xf} outside [{-X_LIMIT}, {X_LIMIT}]"
    if abs(pf) > PHI_LIMIT + 1e-12:
        return f"phi={pf} outside [{-PHI_LIMIT:.4f}, {PHI_LIMIT:.4f}] rad (+-0.3 pi)"
    return None


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z, with w >= 0) of a proper 3x3 rotation matrix."""
    m = np.asarray(mat, dtype=float)
    if m.shape != (3, 3) or abs(np.linalg.det(m) - 1.0) > 1e-6:
        raise ValueError("rotation matrix must be a proper 3x3 rotation (det = +1)")
    tr = np.trace(m)
    # Shepperd: divide by the largest of the four candidates for numerical stability.
    if tr > max(m[0, 0], m[1, 1], m[2, 2]):
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    quat = np.array(q)
    quat /= np.linalg.norm(quat)
    return quat if quat[0] >= 0 else -quat


def zone_sensor_pose(zone: Zone, x: float, phi: float, height: float) -> np.ndarray:
    """World 4x4 pose of the sensor frame for a glance at (x, phi) in ``zone``.

    The pad face centre sits ``height`` above the zone surface at x * half_width along the zone's
    x axis; the face points down (sensor z = -zone z) and is then tilted by ``phi`` about the
    zone's y axis: R = R_zone Ry(phi) Ry(pi). So sensor y = zone y and sensor x = -zone x when
    phi = 0 (the LWR4 reaches face-down poses by bending in its x-z plane, which flips x).
    """
    vals = np.array([x, phi, height], dtype=float)
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"glance parameters must be finite, got x={x}, phi={phi}, h={height}")
    if abs(x) > X_LIMIT + 1e-9:
        raise ValueError(f"x must be in [-1, 1], got {x}")
    if abs(phi) > PHI_LIMIT + 1e-9:
        raise ValueError(f"phi must be in [-0.3 pi, 0.3 pi], got {phi}")
    rz = zone.rotation()
    pose = np.eye(4)
    pose[:3, :3] = rz @ rot_y(phi + np.pi)
    pose[:3, 3] = np.asarray(zone.origin) + rz @ np.array([x * zone.half_width, 0.0, height])
    return pose
