"""Tactile augmentation for training: the sensor defects the simulator's `noise` option
(haptic_sim/noise.py, world.yaml) gives a live Myrmex, drawn afresh for every glance of every
training episode, so a model learns to read through any one sensor's dead taxels, gain spread
and frame noise.

Applied to the raw [0, 1] pressure image of a glance that touched (a failed glance is all
zeros, as the agent node sends it), before the L1 normalisation the model reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

TAXELS = 256


@dataclass(frozen=True)
class TactileAugment:
    tactile_std: float = 0.0  # Gaussian per taxel (normalised pressure)
    dead_taxels: int = 0  # taxels read as 0
    gain_std: float = 0.0  # each taxel reads (1 + N(0, gain_std)) x

    def __post_init__(self) -> None:
        for name in ("tactile_std", "dead_taxels", "gain_std"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"training.noise_{name} must be a finite number >= 0, "
                                 f"got {v!r}")
        if int(self.dead_taxels) != self.dead_taxels or self.dead_taxels > TAXELS:
            raise ValueError(f"training.noise_dead_taxels must be an integer <= {TAXELS}, "
                             f"got {self.dead_taxels!r}")
        if self.gain_std > 0.5:
            raise ValueError(f"training.noise_gain_std must be <= 0.5 (a gain can go "
                             f"negative), got {self.gain_std}")

    @property
    def on(self) -> bool:
        return bool(self.tactile_std or self.dead_taxels or self.gain_std)

    def __call__(self, raw: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        """raw (B, 256) in [0, 1] -> the same images as a defective sensor reads them."""
        touched = raw.sum(dim=-1, keepdim=True) > 0
        out = raw
        if self.gain_std:
            gain = 1.0 + self.gain_std * torch.randn(raw.shape, generator=gen)
            out = (out * gain).clamp(0.0, 1.0)  # as the simulator: gain, clip, then noise
        if self.dead_taxels:
            keys = torch.rand(raw.shape, generator=gen)
            dead = keys.argsort(dim=-1)[:, : int(self.dead_taxels)]
            out = out.scatter(-1, dead, 0.0)
        if self.tactile_std:
            out = out + self.tactile_std * torch.randn(raw.shape, generator=gen)
        return torch.where(touched, out.clamp(0.0, 1.0), raw)
