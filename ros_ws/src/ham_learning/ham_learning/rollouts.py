"""Evaluating a policy on the cached glance table: the accuracy after each glance over
balanced, seeded batches, and the stop-when-sure answer. Shared by training (its evaluations
during and after training) and `ham_evaluate`, neither importing the other."""

from __future__ import annotations

from typing import Any

import torch
from haptic_dataset.lookup import GlanceTable

from .model import HAM

EVAL_CHUNK = 640  # episodes per evaluation rollout (measured fastest: 640 of 320..6400)


@torch.inference_mode()
def evaluate_policy(model: HAM, table: GlanceTable, glances: int, random_policy: bool,
                    batch_size: int = 64, batches: int = 100, seed: int = 12345,
                    matmul: str = "float32") -> dict[str, Any]:
    """Accuracy over `batches` balanced batches (every object batch_size / classes times),
    after each glance (the last is the model's answer); its own seed, so evaluations during
    training are comparable.

    The batches run EVAL_CHUNK episodes at a time, with each episode's draws
    those it gets batch by batch (the same numbers; `resample` poses, whose draws depend on
    the poses, and batch sizes that are not a multiple of 8 still go batch by batch).
    `matmul="bfloat16"` evaluates with the rollout's bfloat16 matmuls (faster, not exactly
    the float32 model the agent runs)."""
    n_cls = table.classes
    correct = torch.zeros(glances)
    per_class = torch.zeros(n_cls)
    total = 0
    for lab, lpg in evaluation_beliefs(model, table, glances, random_policy, batch_size,
                                       batches, seed, matmul):
        hit = lpg.argmax(-1) == lab[:, None]  # (B, T)
        correct += hit.float().sum(0)
        per_class.index_add_(0, lab, hit[:, -1].float())
        total += lab.shape[0]
    by_glance = (correct / total).tolist()
    return {"accuracy": by_glance[-1], "accuracy_by_glance": by_glance,
            "accuracy_per_object": (per_class / (total / n_cls)).tolist(), "episodes": total}


@torch.inference_mode()
def evaluation_beliefs(model: HAM, table: GlanceTable, glances: int, random_policy: bool,
                       batch_size: int = 64, batches: int = 100, seed: int = 12345,
                       matmul: str = "float32") -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The evaluation episodes of `evaluate_policy`: (labels (B,), log-probabilities after
    each glance (B, T, C)) per rollout."""
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    n_cls = table.classes
    labels = torch.arange(n_cls).repeat_interleave(max(1, batch_size // n_cls))
    b = labels.shape[0]
    sensor = table.lookup
    if (random_policy or model.config.out_of_range == "clip") and b % 8 == 0:
        draw = torch.rand if random_policy else torch.randn
        noise = draw((batches, glances, b, 2), generator=gen).transpose(0, 1)
        per = max(1, EVAL_CHUNK // b)  # batches per rollout
        runs = []
        for i in range(0, batches, per):
            n = min(per, batches - i)
            lab = labels.repeat(n)
            ep = model.rollout(sensor, lab, glances, random_policy=random_policy,
                               every_glance=True, matmul=matmul,
                               noise=noise[:, i:i + n].reshape(glances, n * b, 2))
            runs.append((lab, ep.log_probs_by_glance))
        return runs
    return [(labels, model.rollout(sensor, labels, glances, random_policy=random_policy,
                                   generator=gen, every_glance=True,
                                   matmul=matmul).log_probs_by_glance)
            for _ in range(batches)]


def stop_when_sure(log_probs_by_glance: torch.Tensor, labels: torch.Tensor,
                   confidence: float) -> tuple[float, float]:
    """(accuracy, mean glances used) when each episode stops at its first glance whose top
    probability reaches `confidence` (at most all T): the answer is that glance's belief.
    `confidence` > 1 never stops early (the fixed-count answer)."""
    top, guess = log_probs_by_glance.exp().max(-1)  # (B, T)
    sure = top >= confidence
    sure[:, -1] = True
    stop = sure.float().argmax(-1)  # index of the first sure glance
    answer = guess.gather(1, stop[:, None])[:, 0]
    return float((answer == labels).float().mean()), float(stop.float().mean()) + 1.0
