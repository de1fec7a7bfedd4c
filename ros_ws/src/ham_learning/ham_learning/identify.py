"""One online identification with a trained HAM, without ROS: the episode step API (`begin`,
`next_pose`, `step`: the calls training makes on the dataset) against a glance function.

`glance(x, phi)` runs one glance wherever the poses go (the agent: an execute_glance goal) and
returns its outcome code and 16 x 16 pressure image (all-zero for a failed glance, as in the
dataset). After each glance `on_glance(step)` gets the belief; with `sure` > 0 the
identification ends at the first glance whose top probability reaches it; `cancelled()` is
asked before each glance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.lookup import normalise_pressure

from .arithmetic import inference_context
from .model import HAM, EpisodeState

Glance = Callable[[float, float], tuple[int, np.ndarray]]


@dataclass(frozen=True)
class GlanceStep:
    """The belief after glance `done` of `planned`, at (x, phi [rad]) with `outcome`."""

    done: int
    planned: int
    x: float
    phi: float
    outcome: int
    probabilities: list[float]
    next_x: float  # where the policy would glance next (greedy)
    next_phi: float  # rad


@dataclass
class Identification:
    class_names: list[str]
    x: list[float] = field(default_factory=list)
    phi: list[float] = field(default_factory=list)
    outcomes: list[int] = field(default_factory=list)
    probabilities: list[float] = field(default_factory=list)
    label: str = ""
    cancelled: bool = False

    def summary(self, planned: int, sure: float) -> str:
        if self.cancelled:
            return (f"cancelled after {len(self.x)} of {planned} glances"
                    + (f"; belief so far: {self.label}" if self.label else ""))
        early = f" of {planned} (sure: p >= {sure:g})" if len(self.x) < planned else ""
        return (f"{self.label} (p = {max(self.probabilities):.3f}) after {len(self.x)}{early} "
                "glances")


@torch.inference_mode()
def identify(model: HAM, class_names: list[str], glance: Glance, planned: int, *,
             sure: float = 0.0, greedy: bool = True, generator: torch.Generator | None = None,
             matmul: str = "float32", on_glance: Callable[[GlanceStep], None] | None = None,
             cancelled: Callable[[], bool] = lambda: False) -> Identification:
    """Up to `planned` glances; the most probable object (see the module docstring)."""
    out = Identification(list(class_names))
    state: EpisodeState = model.begin(1)
    probs = None
    for k in range(planned):
        if cancelled():
            out.cancelled = True
            break
        pose, _, _ = model.next_pose(state, greedy=greedy, generator=generator)
        x, phi = float(pose[0, 0]), float(pose[0, 1]) * PHI_LIMIT
        outcome, image = glance(x, phi)
        p = normalise_pressure(torch.as_tensor(image, dtype=torch.float32).reshape(1, -1))
        with inference_context(matmul):
            state = model.step(state, p, pose)
        probs = state.log_probs.exp()[0]
        out.x.append(x)
        out.phi.append(phi)
        out.outcomes.append(int(outcome))
        if on_glance is not None:
            nxt, _ = model.propose(state.h, greedy=True)
            on_glance(GlanceStep(k + 1, planned, x, phi, int(outcome), probs.tolist(),
                                 float(nxt[0, 0]), float(nxt[0, 1]) * PHI_LIMIT))
        if sure > 0.0 and float(probs.max()) >= sure:
            break
    if probs is not None:
        out.probabilities = probs.tolist()
        out.label = class_names[int(torch.argmax(probs))]
    return out
