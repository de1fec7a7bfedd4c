"""Sensor realism: the `noise` section of world.yaml (all off by default).

    noise:
      force_std: 0.0      # N, Gaussian per F/T force axis and reading
      torque_std: 0.0     # N m, per torque axis
      tactile_std: 0.0    # normalised pressure, Gaussian per taxel and frame
      dead_taxels: 0      # taxels that always read 0 (a Myrmex with broken cells)
      gain_std: 0.0       # per-taxel gain spread: each taxel reads (1 + N(0, gain_std)) x

Dead taxels and gains are the sensor's own, drawn once from the simulator's seed; the Gaussian
noise is drawn per reading from the same generator, so a seeded lockstep run repeats exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np


@dataclass(frozen=True)
class SensorNoise:
    force_std: float = 0.0
    torque_std: float = 0.0
    tactile_std: float = 0.0
    dead_taxels: int = 0
    gain_std: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"noise.{f.name} must be a finite number >= 0, got {v!r}")
        if int(self.dead_taxels) != self.dead_taxels:
            raise ValueError(f"noise.dead_taxels must be an integer, got {self.dead_taxels!r}")
        if self.gain_std > 0.5:
            raise ValueError(f"noise.gain_std must be <= 0.5 (a gain can go negative), got "
                             f"{self.gain_std}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None) -> SensorNoise:
        raw = dict(raw or {})
        unknown = set(raw) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"noise: unknown keys {sorted(unknown)} (known: "
                             f"{[f.name for f in fields(cls)]})")
        return cls(**raw)

    def taxel_map(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray | None:
        """Per-taxel gain (0 for a dead taxel); None when both are off (no draw made)."""
        n = shape[0] * shape[1]
        if self.dead_taxels > n:
            raise ValueError(f"noise.dead_taxels {self.dead_taxels} > the array's {n} taxels")
        if not self.dead_taxels and not self.gain_std:
            return None
        gain = 1.0 + rng.normal(0.0, self.gain_std, shape) if self.gain_std \
            else np.ones(shape)
        if self.dead_taxels:
            gain.flat[rng.choice(n, int(self.dead_taxels), replace=False)] = 0.0
        return gain.astype(np.float32)
