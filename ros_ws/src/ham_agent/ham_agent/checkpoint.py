"""HAM checkpoints: weights plus the config that built them, loaded safely (weights only).

Layout (a dict, `torch.save`d): format, version, model (HamConfig dict), state_dict, meta
(glances, step, policy, objects, dataset checksum, metrics). `torch.load(weights_only=True)`
never unpickles code; every key, the config and each tensor's shape are checked, and any
problem raises CheckpointError naming the file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from .model import HAM, HamConfig

FORMAT = "ham-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, or not a HAM checkpoint of this version."""


def save_checkpoint(path: str | os.PathLike, model: HAM, meta: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": FORMAT, "version": VERSION, "model": model.config.to_dict(),
            # float16 on disk (1.4 MB instead of 2.8 per model), float32 again on load
            "state_dict": {k: v.detach().to(torch.float16) for k, v in
                           model.state_dict().items()},
            "meta": meta}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        torch.save(blob, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | os.PathLike) -> tuple[HAM, dict[str, Any]]:
    """The model (eval mode) and its meta; CheckpointError on anything unexpected."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle/zip errors of a damaged or foreign file
        raise CheckpointError(f"{path}: not a loadable checkpoint ({exc})") from exc
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a {FORMAT} file")
    if blob.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {blob.get('version')} != {VERSION}")
    for key in ("model", "state_dict", "meta"):
        if not isinstance(blob.get(key), dict):
            raise CheckpointError(f"{path}: '{key}' missing or malformed")
    try:
        model = HAM(HamConfig(**blob["model"]))
        model.load_state_dict({k: v.float() for k, v in blob["state_dict"].items()},
                              strict=True)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: weights do not fit the model ({exc})") from exc
    if not all(torch.isfinite(v).all() for v in model.state_dict().values()):
        raise CheckpointError(f"{path}: non-finite weights")
    model.eval()
    return model, blob["meta"]
