"""HAM checkpoints: weights plus the config that built them, loaded safely (weights only).

Layout (a dict, `torch.save`d): format, version, model (HamConfig dict), state_dict, meta
(glances, step, policy, objects, dataset checksum, metrics). `torch.load(weights_only=True)`
never unpickles code; every key, the config and each tensor's shape are checked, and any
problem raises CheckpointError naming the file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from .model import HAM, HamConfig

FORMAT = "ham-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, or not a HAM checkpoint of this version."""


def save_checkpoint(path: str | os.PathLike, model: HAM, meta: dict[str, Any]) -> Path:
    blob = {"format": FORMAT, "version": VERSION, "model": model.config.to_dict(),
            # float16 on disk (1.4 MB instead of 2.8 per model), float32 again on load
            "state_dict": {k: v.detach().to(torch.float16) for k, v in
                           model.state_dict().items()},
            "meta": meta}
    return atomic_save(blob, path)


def atomic_save(obj: Any, path: str | os.PathLike) -> Path:
    """`torch.save` to a temporary file beside `path`, then rename it over `path`: a reader
    (or a run killed mid-write) sees the old file or the new one, never half of one."""
    return _atomic(path, lambda tmp: torch.save(obj, tmp))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return _atomic(path, lambda tmp: Path(tmp).write_text(text))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return _atomic(path, lambda tmp: Path(tmp).write_bytes(data))


def _atomic(path: str | os.PathLike, write: Callable[[str], Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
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
    state = blob["state_dict"]
    bad = [k for k, v in state.items() if not isinstance(k, str) or not torch.is_tensor(v)
           or not v.is_floating_point()]
    if bad:
        raise CheckpointError(f"{path}: state_dict entries {bad[:5]} are not float tensors")
    try:
        config = HamConfig(**blob["model"])
        with torch.device("meta"):  # the shapes the config makes, nothing allocated yet
            want = {k: tuple(v.shape) for k, v in HAM(config).state_dict().items()}
    except (TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: 'model' is not a valid HAM config ({exc})") from exc
    got = {k: tuple(v.shape) for k, v in state.items()}
    if got != want:
        diff = sorted(k for k in set(got) | set(want) if got.get(k) != want.get(k))
        raise CheckpointError(f"{path}: weights do not fit the model: {len(diff)} entries "
                              f"differ, e.g. {diff[0]!r}: {got.get(diff[0])} in the file, "
                              f"{want.get(diff[0])} for its config")
    try:
        model = HAM(config)
        model.load_state_dict({k: v.float() for k, v in state.items()}, strict=True)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: weights do not fit the model ({exc})") from exc
    if not all(torch.isfinite(v).all() for v in model.state_dict().values()):
        raise CheckpointError(f"{path}: non-finite weights")
    _check_meta(path, blob["meta"], config)
    model.eval()
    return model, blob["meta"]


def _check_meta(path: Path, meta: dict[str, Any], config: HamConfig) -> None:
    """What the agent and the evaluation read from `meta`, if present: `objects` (one distinct
    name per class, in label order) and `glances` (a count >= 1)."""
    objects = meta.get("objects")
    if objects is not None and (
            not isinstance(objects, list) or len(objects) != config.classes
            or not all(isinstance(o, str) and o for o in objects)
            or len(set(objects)) != len(objects)):
        raise CheckpointError(f"{path}: meta 'objects' must be {config.classes} distinct "
                              f"names (one per class), got {objects!r:.200}")
    glances = meta.get("glances")
    if glances is not None and (isinstance(glances, bool) or not isinstance(glances, int)
                                or glances < 1):
        raise CheckpointError(f"{path}: meta 'glances' must be a count >= 1, got {glances!r}")
