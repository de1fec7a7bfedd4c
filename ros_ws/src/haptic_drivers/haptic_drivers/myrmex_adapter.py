"""Myrmex raw stream -> the stack's tactile image, without ROS.

The Myrmex reports one frame of ``rows x cols`` (16 x 16) 12-bit ADC values, row-major in the
device's own taxel order, and *inverted*: an unloaded taxel reads ``full_scale`` (4095), a fully
pressed one 0. As in the public Myrmex tools, pressure = 1 - raw / full_scale (``inverted``
false: raw / full_scale, for firmware that already reports pressure).

The contract's image (haptic_common.messages; docs/architecture.md, "Taxel order") is 16 x 16
float32, normalised pressure in [0, 1], in the sensor frame ``myrmex_sensor``:

    image[i, j]  is the taxel centred at  x = (7.5 - j) * 5 mm,  y = (7.5 - i) * 5 mm

(the pad seen from the robot side, looking through it along +z). How the device's order sits on
the pad depends on how the pad is mounted, so ``rotate`` and ``flip_rows`` / ``flip_cols`` map
it onto that order, in this sequence:

    1. reshape the flat stream row-major to (rows, cols);
    2. rotate by ``rotate`` degrees counter-clockwise (0, 90, 180, 270; as ``np.rot90`` and as
       the array is printed: rotate 90 moves the device's top-right taxel to image[0, 0]);
    3. ``flip_rows``: reverse the row order (image[::-1, :]);
    4. ``flip_cols``: reverse the column order (image[:, ::-1]).

Calibrate once by pressing one taxel near the +x, +y corner of ``myrmex_sensor``: it must show
up at image[0, 0]. ``zero_threshold`` zeroes pressures below it (the unloaded pad's ADC noise,
so the glance controller's "any taxel >= threshold" and the learner see a clean background).

Input is refused, never clamped: a wrong value count, a value outside [0, full_scale] or a
non-finite value raises ValueError and produces nothing (the node drops the frame: a corrupted
frame must not look like a contact).

``DEFAULTS`` is the parameter set; the node declares it and config/adapters.yaml restates it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

DEFAULTS: dict[str, Any] = {
    "rows": 16,              # taxels per device row block (Myrmex: 16 x 16)
    "cols": 16,
    "full_scale": 4095,      # ADC counts: 12-bit
    "inverted": True,        # raw full_scale = unloaded (the Myrmex's convention)
    "rotate": 0,             # degrees counter-clockwise, after reshaping row-major
    "flip_rows": False,      # reverse the row order after rotating
    "flip_cols": False,      # reverse the column order after rotating (and flip_rows)
    "zero_threshold": 0.0,   # normalised: pressure below this -> 0 (0 = off)
}
ROTATIONS = (0, 90, 180, 270)


@dataclass(frozen=True)
class MyrmexParams:
    """Parameters of the Myrmex adapter (see DEFAULTS and the module docstring)."""

    rows: int = DEFAULTS["rows"]
    cols: int = DEFAULTS["cols"]
    full_scale: int = DEFAULTS["full_scale"]
    inverted: bool = DEFAULTS["inverted"]
    rotate: int = DEFAULTS["rotate"]
    flip_rows: bool = DEFAULTS["flip_rows"]
    flip_cols: bool = DEFAULTS["flip_cols"]
    zero_threshold: float = DEFAULTS["zero_threshold"]

    def __post_init__(self) -> None:
        for name in ("rows", "cols", "full_scale"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("inverted", "flip_rows", "flip_cols"):
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{name} must be true or false, got {v!r}")
            object.__setattr__(self, name, bool(v))
        if isinstance(self.rotate, bool) or self.rotate not in ROTATIONS:
            raise ValueError(f"rotate must be one of {list(ROTATIONS)} (degrees "
                             f"counter-clockwise), got {self.rotate!r}")
        object.__setattr__(self, "rotate", int(self.rotate))
        z = self.zero_threshold
        if isinstance(z, bool) or not isinstance(z, (int, float, np.floating, np.integer)) \
                or not math.isfinite(z) or not 0.0 <= z < 1.0:
            raise ValueError(f"zero_threshold must be in [0, 1), got {z!r}")
        object.__setattr__(self, "zero_threshold", float(z))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> MyrmexParams:
        d = dict(d or {})
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown myrmex_adapter parameters: {sorted(unknown)}")
        return cls(**d)

    @property
    def count(self) -> int:
        """Values per raw frame."""
        return self.rows * self.cols

    @property
    def image_shape(self) -> tuple[int, int]:
        """Shape of the adapted image (a quarter turn swaps rows and cols)."""
        return (self.cols, self.rows) if self.rotate in (90, 270) else (self.rows, self.cols)


class MyrmexAdapter:
    """Raw Myrmex frames -> pressure images; stateless apart from its parameters."""

    def __init__(self, params: MyrmexParams | None = None) -> None:
        self.params = params or MyrmexParams()

    def convert(self, raw: Sequence[float] | np.ndarray) -> np.ndarray:
        """A new float32 pressure image in [0, 1] in the contract's taxel order.

        `raw`: the frame's values row-major, flat (rows * cols,) or shaped (rows, cols).
        Raises ValueError on a wrong count, a non-finite value or one outside [0, full_scale].
        """
        p = self.params
        arr = np.asarray(raw)
        if arr.dtype.kind not in "iuf":
            raise ValueError(f"raw frame must be numeric, got dtype {arr.dtype}")
        if arr.shape not in ((p.count,), (p.rows, p.cols)):
            raise ValueError(f"raw frame must have {p.count} values ({p.rows}x{p.cols}), got "
                             f"shape {arr.shape}")
        values = arr.astype(np.float64).reshape(p.rows, p.cols)
        if not np.all(np.isfinite(values)):
            bad = int(np.count_nonzero(~np.isfinite(values)))
            raise ValueError(f"raw frame has {bad} non-finite values")
        out_of_range = (values < 0.0) | (values > p.full_scale)
        if out_of_range.any():
            first = values[out_of_range][0]
            raise ValueError(f"raw frame has {int(out_of_range.sum())} values outside "
                             f"[0, {p.full_scale}] (e.g. {first:g})")
        pressure = values / p.full_scale
        if p.inverted:
            pressure = 1.0 - pressure
        pressure = np.rot90(pressure, k=p.rotate // 90)
        if p.flip_rows:
            pressure = pressure[::-1, :]
        if p.flip_cols:
            pressure = pressure[:, ::-1]
        if p.zero_threshold > 0.0:
            pressure = np.where(pressure < p.zero_threshold, 0.0, pressure)
        return np.ascontiguousarray(np.clip(pressure, 0.0, 1.0), dtype=np.float32)
