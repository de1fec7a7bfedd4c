"""refine_ham's episodes on the agent's own robot stack, one after another: each placement
through sim/place_object, each glance through execute_glance (a cancel stops after the
current episode). ham_bringup.refine_cluster's ClusterRunner runs the same over Ray."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from ham_learning.model import HAM
from ham_learning.refine import (
    EpisodeRecord,
    Placement,
    RefineCancelled,
    greedy_answer,
    policy_episode,
)


class NodeRunner:
    def __init__(self, place: Callable[[str, str, float, float, float], None],
                 image: Callable[[str, float, float], np.ndarray], matmul: str, zone: str,
                 names: list[str], cancelled: Callable[[], bool]) -> None:
        self._place_fn, self._image_fn, self.matmul = place, image, matmul
        self.zone, self.names, self.cancelled = zone, names, cancelled

    def _glance(self, x: float, phi: float) -> np.ndarray:
        return self._image_fn(self.zone, x, phi)

    def _place(self, p: Placement) -> None:
        self._place_fn(self.names[p.obj], self.zone, p.dx, p.dy, p.dyaw)

    def episodes(self, model: HAM, jobs, done) -> list[EpisodeRecord]:
        out = []
        for job in jobs:
            if out and self.cancelled():
                raise RefineCancelled(len(out))
            self._place(job.placement)
            out.append(policy_episode(model, self._glance, job.noise, self.matmul))
            done(len(out) - 1)
        return out

    def answers(self, model: HAM, placements, glances: int, done) -> list[int]:
        out = []
        for p in placements:
            self._place(p)
            out.append(greedy_answer(model, self._glance, glances, self.matmul))
            done(len(out) - 1, out[-1])
        return out
