"""The cached glances as the learner sees them: nearest grid entry for any (x, phi), batched.

Inputs are normalised poses: x in [-1, 1] as in the zone frame, phi / (0.3 pi) in [-1, 1].
Each stored image is flattened to 256 values and L1-normalised when non-zero (an image's
shape, not its total force, carries the object). Failed glances (HIGH_FORCE, DEVIATION, ...)
are all-zero images in the dataset and stay all-zero here: the model sees "no tactile
contact at this pose", which is what the robot would report, plus the pose itself.
"""

from __future__ import annotations

import numpy as np
import torch
from haptic_common.zones import PHI_LIMIT

from .dataset import GlanceDataset

PHI_SCALE = PHI_LIMIT  # rad per unit of normalised phi (the pose space's +-0.3 pi)


def normalise_pressure(p: torch.Tensor) -> torch.Tensor:
    """L1-normalise each row of (..., 256) where its sum is non-zero."""
    s = p.sum(dim=-1, keepdim=True)
    return torch.where(s > 0, p / s.clamp_min(1e-12), p)


class GlanceTable:
    """(object, x, phi) grid of normalised pressure vectors with nearest-neighbour lookup."""

    def __init__(self, ds: GlanceDataset) -> None:
        x, phi = np.asarray(ds.x), np.asarray(ds.phi) / PHI_SCALE
        for name, a in (("x", x), ("phi", phi)):
            step = np.diff(a)
            if len(a) > 1 and not np.allclose(step, step[0], rtol=1e-6, atol=1e-9):
                raise ValueError(f"grid {name} is not uniform: nearest lookup needs a step")
        self.x0, self.p0 = float(x[0]), float(phi[0])
        self.dx = float(x[1] - x[0]) if len(x) > 1 else 1.0
        self.dp = float(phi[1] - phi[0]) if len(phi) > 1 else 1.0
        self.nx, self.np_ = len(x), len(phi)
        self.objects = ds.objects
        flat = torch.from_numpy(ds.pressure.reshape(*ds.pressure.shape[:3], -1).copy())
        self.table = normalise_pressure(flat.float())  # (O, X, P, 256)
        self.flat = self.table.reshape(-1, self.table.shape[-1])  # (O * X * P, 256), a view
        self.raw_flat = flat.float().reshape(-1, flat.shape[-1])  # [0, 1]: for augmentation
        self.success = torch.from_numpy(ds.outcome == 0)
        # the same arithmetic as `indices`, on both pose columns at once (`lookup`)
        self._origin = torch.tensor([self.x0, self.p0], dtype=torch.float32)
        self._step = torch.tensor([self.dx, self.dp], dtype=torch.float32)
        self._low = torch.zeros(2)
        self._top = torch.tensor([self.nx - 1, self.np_ - 1], dtype=torch.float32)
        self._stride = torch.tensor([self.np_, 1], dtype=torch.float32)  # exact integers

    @property
    def classes(self) -> int:
        return len(self.objects)

    def indices(self, x: torch.Tensor, phi_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest grid indices of normalised poses (clamped onto the grid)."""
        ix = torch.round((x - self.x0) / self.dx).long().clamp_(0, self.nx - 1)
        ip = torch.round((phi_n - self.p0) / self.dp).long().clamp_(0, self.np_ - 1)
        return ix, ip

    def __call__(self, labels: torch.Tensor, x: torch.Tensor, phi_n: torch.Tensor) -> torch.Tensor:
        """Pressure vectors (B, 256) for objects `labels` (B,) at poses x, phi_n (B,)."""
        ix, ip = self.indices(x, phi_n)
        return self.flat.index_select(0, (labels * self.nx + ix) * self.np_ + ip)

    def lookup(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """`self(labels, pose[:, 0], pose[:, 1])` in fewer ops (the trainer's sensor): the
        same float32 rounding onto the grid, one gather from the flat table."""
        return self.flat.index_select(0, self._flat_index(labels, pose))

    def lookup_raw(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """`lookup`'s images before the L1 normalisation (raw pressure in [0, 1])."""
        return self.raw_flat.index_select(0, self._flat_index(labels, pose))

    def _flat_index(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        idx = torch.round((pose - self._origin) / self._step).clamp_(self._low, self._top)
        return torch.mv(idx, self._stride).add_(labels, alpha=self.nx * self.np_).long()
