"""Tactile augmentation for training, applied to the raw [0, 1] pressure image of a glance
that touched (a failed glance is all zeros, as the agent node sends it), before the L1
normalisation the model reads:

- ``TactileAugment``: the sensor defects the simulator's `noise` option (haptic_sim/noise.py,
  world.yaml) gives a live Myrmex, drawn afresh for every glance, so a model learns to read
  through any one sensor's dead taxels, gain spread and frame noise.
- ``yaw_images``: the image the same glance gives on an object turned by a small yaw, made
  from the grid's image (the dataset has none of turned objects).

Why a yaw model, not a rotation: every object is an extrusion along the zone's y axis
(world.yaml), so a pad tilted by phi about its y axis meets a face, edge or ridge along a whole
line. Turned by yaw, that line is no longer parallel to the tilt axis: its gap to the pad grows
along the pad's y by tan(phi) sin(yaw) per metre (3.1 mm over the 8 cm pad at phi = 0.13 pi,
yaw 5 deg, six times the 0.5 mm tactile trigger), so the pad touches one end first and the
image is a short stub, not a line. Measured in the plain loop on zone_2 (32 placements each):
the 1-glance model trained without this fell from 100 % to 56 % under +-5 deg yaw, and stayed
at 100 % under +-1 cm shifts.
The model here: rotate the image by yaw about the pad centre, then lower each row by the gap
(pressure = depth / full_scale_depth, world.yaml) and press on until the deepest taxel is as
deep as before (the tactile event). Against the simulator's own turned glances (24 random
poses at -5 and +5 deg) the L1-normalised images' cosine similarity is 0.87 median (5th
percentile 0.74), 0.37 for the unturned image; on 23 more, tilted glances 0.89 (unturned
0.36), level ones 0.94 (unturned 0.90: a level pad only sees the line turn). Nearest-taxel
instead of bilinear rotation matched worse there (tilted 0.67, level 0.87).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

TAXELS = 256
# The Myrmex as simulated (world.yaml tactile; ham_learning reads no simulator config, so
# tests/ham_learning/test_augment.py keeps these equal to it)
ROWS = COLS = 16
PITCH = 0.005  # m: taxel pitch (world.yaml tactile.pitch)
FULL_SCALE_DEPTH = 0.002  # m: depth read as pressure 1.0 (world.yaml tactile.full_scale_depth)
MAX_YAW_DEG = 30.0  # beyond this an object's footprint turns off the glance line: no model


def yaw_images(raw: torch.Tensor, phi: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """raw (B, 256) in [0, 1] at pad tilts phi (B,) rad -> the images on objects turned by
    yaw (B,) rad (see the module docstring). Untouched images stay all zeros."""
    b = raw.shape[0]
    img = raw.reshape(b, 1, ROWS, COLS)
    c, s = torch.cos(yaw), torch.sin(yaw)
    zero = torch.zeros_like(c)
    theta = torch.stack((torch.stack((c, -s, zero), 1), torch.stack((s, c, zero), 1)), 1)
    grid = F.affine_grid(theta.to(img.dtype), list(img.shape), align_corners=False)
    turned = F.grid_sample(img, grid, mode="bilinear", padding_mode="zeros",
                           align_corners=False)[:, 0]
    rows = (torch.arange(ROWS, dtype=raw.dtype) - (ROWS - 1) / 2) * PITCH
    gap = (-(s * torch.tan(phi))[:, None] * rows / FULL_SCALE_DEPTH)[:, :, None]  # (B, R, 1)
    touched = turned > 1e-3
    lowered = turned - gap
    neg = torch.tensor(-torch.inf, dtype=raw.dtype)
    deepest = torch.where(touched, turned, neg).amax(dim=(1, 2), keepdim=True)
    deepest_now = torch.where(touched, lowered, neg).amax(dim=(1, 2), keepdim=True)
    press = torch.where(touched.any(dim=(1, 2), keepdim=True), deepest - deepest_now, 0.0)
    out = torch.where(touched, (lowered + press).clamp(0.0, 1.0), 0.0).reshape(b, -1)
    return torch.where(raw.sum(dim=-1, keepdim=True) > 0, out, raw)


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
