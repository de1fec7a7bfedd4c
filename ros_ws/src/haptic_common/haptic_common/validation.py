"""Input checks shared by the controllers, the simulator and drivers: refuse, never clamp."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def finite_vector(name: str, value: Sequence[float] | np.ndarray, n: int) -> np.ndarray:
    """A checked float copy of `value`: shape (n,), all finite; ValueError naming `name`."""
    arr = np.array(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr
