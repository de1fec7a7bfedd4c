"""The models the agent serves, one per glance count, loaded on first use from `models_dir`
(shipped: ham_learning/models); a model trained or refined in the node replaces its entry."""

from __future__ import annotations

from pathlib import Path

from ham_learning.checkpoint import CheckpointError, load_checkpoint
from ham_learning.model import HAM
from ham_learning.paths import model_name


class ModelStore:
    def __init__(self, models_dir: Path) -> None:
        self.models_dir = Path(models_dir)
        self._models: dict[int, tuple[HAM, dict]] = {}

    def get(self, glances: int) -> tuple[HAM, dict]:
        """The model trained for `glances` glances; CheckpointError naming the file if it is
        missing, damaged, or not a model that names its classes for that many glances."""
        if glances not in self._models:
            path = self.models_dir / model_name(glances, False)
            model, meta = load_checkpoint(path)
            if "objects" not in meta:
                raise CheckpointError(f"{path}: meta lacks 'objects' (the class names)")
            if meta.get("glances", glances) != glances:
                raise CheckpointError(f"{path}: trained for {meta['glances']} glances, not "
                                      f"{glances}")
            self._models[glances] = model, meta
        return self._models[glances]

    def serve(self, glances: int, checkpoint: Path) -> None:
        """Serve the model in `checkpoint` for `glances` (as the file holds it)."""
        self._models[glances] = load_checkpoint(checkpoint)

    def available(self) -> list[str]:
        return sorted(p.name for p in self.models_dir.glob("ham_g*.pt"))
