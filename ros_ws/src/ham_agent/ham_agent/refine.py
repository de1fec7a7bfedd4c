"""Online refinement (the paper's transfer-learning future work): REINFORCE on live glances.

A dataset-trained HAM keeps learning from episodes run on the robot itself: the same step API
(`begin`, `next_pose`, `step`) and the same loss (`ham_loss`: NLL + baseline + REINFORCE) as
training on the cache, with each glance's pressure image from the robot instead of the nearest
dataset entry. Episodes are collected one by one (each costs real glances) and the model is
updated every `batch` episodes. No ROS here: the agent node's `refine_ham` action gives the
glances (`glance(x, phi) -> image`).

One REINFORCE run's end point swings with its chance draws (through the graph, five runs of the
1-glance model in zone_2 ended at 88.8-98.8 %), so the node scores snapshots on a fixed set of
validation placements and serves the best one (`BestSnapshot`), not the last.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from haptic_common.zones import PHI_LIMIT

from .arithmetic import inference_context
from .lookup import normalise_pressure
from .model import HAM, Episode, Losses, ham_loss

# (x, phi [rad]) -> the 16x16 pressure image of the glance there (all zero for a failed one)
Glance = Callable[[float, float], np.ndarray]


@dataclass
class RefineConfig:
    batch: int = 8  # episodes per update
    # Adam. In 800 live glances (plain loop, zone_2, +-1 cm +-5 deg, the 1-glance model)
    # 1e-4 moved nothing, 1e-3 gave 90 -> 96.5-97.7 % in three runs; through the graph, three
    # runs gave 88.4 -> 90.3, 96.9 and 98.1 %, and 2000 glances 98.8 and 88.8 % (seeds 0 and
    # 5, the last snapshot served; README, "Online refinement": a run's snapshots swing, hence
    # BestSnapshot)
    learning_rate: float = 1e-3
    reinforce_weight: float = 1.0
    baseline_weight: float = 1.0

    def __post_init__(self) -> None:
        if int(self.batch) != self.batch or self.batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {self.batch}")
        for name in ("learning_rate", "reinforce_weight", "baseline_weight"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0.0) or (name == "learning_rate" and v <= 0.0):
                raise ValueError(f"{name} must be finite and > 0 (weights >= 0), got {v}")


class LiveRefiner:
    """Collects live episodes and updates the model every `batch` of them."""

    def __init__(self, model: HAM, cfg: RefineConfig, seed: int = 0,
                 matmul: str = "float32") -> None:
        self.model, self.cfg, self.matmul = model, cfg, matmul
        self.opt = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate)
        self.gen = torch.Generator().manual_seed(seed)
        self._episodes: list[Episode] = []
        self._labels: list[int] = []
        self.updates = 0

    def episode(self, glance: Glance, label: int, glances: int) -> tuple[Episode, bool]:
        """One live episode with the sampled policy (gradients kept); and whether it was
        right."""
        m = self.model
        m.train()
        state = m.begin(1)
        log_pi, baselines, poses = [], [], []
        for _ in range(glances):
            pose, lp, base = m.next_pose(state, generator=self.gen)
            x, phi = float(pose[0, 0]), float(pose[0, 1]) * PHI_LIMIT
            img = np.asarray(glance(x, phi), dtype=np.float32).reshape(1, -1)
            with inference_context(self.matmul):
                state = m.step(state, normalise_pressure(torch.from_numpy(img)), pose,
                               classify=False)
            log_pi.append(lp)
            baselines.append(base)
            poses.append(pose)
        final = m.classify(state.h)
        ep = Episode(final, final[:, None], torch.stack(log_pi, 1), torch.stack(baselines, 1),
                     torch.stack(poses, 1))
        return ep, int(final.argmax(-1)) == label

    def add(self, ep: Episode, label: int) -> Losses | None:
        """Keep an episode; every `batch` episodes, one Adam step on their summed loss."""
        self._episodes.append(ep)
        self._labels.append(label)
        if len(self._episodes) < self.cfg.batch:
            return None
        eps, labels = self._episodes, torch.tensor(self._labels)
        self._episodes, self._labels = [], []
        batch = Episode(*(torch.cat([getattr(e, f) for e in eps]) for f in
                          ("log_probs", "log_probs_by_glance", "log_pi", "baselines", "poses")))
        losses = ham_loss(batch, labels, reinforce_weight=self.cfg.reinforce_weight,
                          baseline_weight=self.cfg.baseline_weight)
        self.opt.zero_grad(set_to_none=True)
        losses.total.backward()
        self.opt.step()
        self.updates += 1
        self.model.eval()
        return losses


@dataclass
class BestSnapshot:
    """The best-scoring snapshot of a model so far (its weights copied), for serving the best
    validated point of a refinement rather than wherever the last update left it. A tie goes to
    the later snapshot: on the same placements it is no worse, and it has seen more of the zone."""

    score: float = -1.0
    updates: int = -1
    state: dict[str, torch.Tensor] = field(default_factory=dict, repr=False)

    def offer(self, score: float, updates: int, model: HAM) -> bool:
        """Keep `model`'s weights if `score` is at least the best so far; True if kept."""
        if not 0.0 <= score <= 1.0:
            raise ValueError(f"a validation score is an accuracy in [0, 1], got {score}")
        if score < self.score:
            return False
        self.score, self.updates = float(score), int(updates)
        self.state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        return True

    def restore(self, model: HAM) -> None:
        """Load the kept weights into `model` (eval mode)."""
        if not self.state:
            raise ValueError("no snapshot offered yet")
        model.load_state_dict(self.state)
        model.eval()
