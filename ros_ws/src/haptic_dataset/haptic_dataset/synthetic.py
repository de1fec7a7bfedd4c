"""A small synthetic dataset in the real format, for unit tests and for trying the learner
without a recording: each object presses a different, pose-dependent blob onto the pad, and
some poses fail. Made with the same part files and assembler as a recording."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from .dataset import TAXELS, DatasetSpec, Row, assemble, load_dataset, save_row


def synthetic_spec(objects: int = 4, nx: int = 9, nphi: int = 9) -> DatasetSpec:
    return DatasetSpec(tuple(f"obj{i}" for i in range(objects)), "zone_1",
                       tuple(np.linspace(-1, 1, nx).tolist()),
                       tuple((np.linspace(-0.3, 0.3, nphi) * math.pi).tolist()))


def synthetic_row(spec: DatasetSpec, obj: int, ix: int, rng: np.random.Generator) -> Row:
    """Object k: a Gaussian blob whose centre moves with x and phi at an object-specific rate
    and whose width is object-specific; at |x| > 0.8 object 0 'fails' (HIGH_FORCE)."""
    n_phi = len(spec.phi)
    row = Row.empty(obj, ix, n_phi)
    rr, cc = np.mgrid[0:TAXELS, 0:TAXELS]
    x = spec.x[ix]
    for ip, phi in enumerate(spec.phi):
        if obj == 0 and abs(x) > 0.8:
            row.outcome[ip] = 1
            continue
        cr = 7.5 + 5.0 * math.sin((obj + 1) * x)
        cw = 7.5 + 4.0 * math.sin(phi * (obj + 1))
        sigma = 1.5 + obj
        img = np.exp(-((rr - cr) ** 2 + (cc - cw) ** 2) / (2 * sigma**2))
        img = img + 0.02 * rng.random(img.shape)
        row.pressure[ip] = np.clip(img, 0.0, 1.0).astype(np.float32)
        row.outcome[ip] = 0
        row.peak_force[ip] = 2.0
        row.sensor_pose[ip] = [0.5, 0.2 + 0.1 * x, 0.8, 1.0, 0.0, 0.0, 0.0]
    row.sim_time[:] = np.arange(n_phi) + 10.0 * ix
    row.messages = ["synthetic"] * n_phi
    return row


def make_synthetic(out: Path, spec: DatasetSpec | None = None, seed: int = 0) -> Path:
    """Write a synthetic dataset file at `out` and return its path."""
    spec = spec or synthetic_spec()
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        for obj, ix in spec.rows():
            save_row(Path(tmp), spec, synthetic_row(spec, obj, ix, rng))
        assemble(Path(tmp), spec, out, {"created": "synthetic", "collector": "synthetic",
                                         "source": "haptic_dataset.synthetic"})
    load_dataset(out, expect=spec)
    return Path(out)
