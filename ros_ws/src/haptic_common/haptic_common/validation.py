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


STAMP_TOLERANCE = 1e-6  # s: a command's stamp against the newest state's (both rounded to ns)


def check_command_stamp(stamp: float, newest: float) -> None:
    """A lockstep driver's check of a command's stamp (s; docs/driver_contract.md, C4: a command
    carries the stamp of the state it answers, or none): ValueError for a stamp later than the
    newest published state (`newest`, s). Such a command answers no state; taken as answering
    one, it would mark every state up to its stamp answered, and the lockstep driver would
    never step again (one bad command froze the graph)."""
    if stamp > newest + STAMP_TOLERANCE:
        raise ValueError(f"stamp {stamp:.6f} s is later than the newest state ({newest:.6f} s): "
                         "a command answers a published state, or is unstamped")


def check_pressure_image(image: np.ndarray, rows: int, cols: int,
                         what: str = "tactile image") -> np.ndarray:
    """The image as a float array if it is a ``rows x cols`` pressure image in [0, 1];
    ValueError naming `what` otherwise."""
    img = np.asarray(image, dtype=float)
    if img.shape != (rows, cols):
        raise ValueError(f"expected a {rows}x{cols} {what}, got {img.shape}")
    if not np.all(np.isfinite(img)):
        raise ValueError(f"{what} has non-finite values")
    if img.min() < 0.0 or img.max() > 1.0:
        raise ValueError(f"{what}: pressure must be in [0, 1], got [{img.min():g}, "
                         f"{img.max():g}]")
    return img
