"""Training and offline evaluation of the HAM on the cached dataset (REINFORCE + NLL).

Every `eval_every` steps the current policy is evaluated on `eval_batches` batches in which
every object appears equally often (the paper's protocol; poses sampled from the policy, with
their own fixed seed so evaluations are comparable), reporting the accuracy after each glance.
An interrupted `train` resumes from its resume file (resume.py)."""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any, Protocol

import torch
from haptic_dataset.dataset import GlanceDataset
from haptic_dataset.lookup import PHI_SCALE, GlanceTable, normalise_pressure

from .arithmetic import MatmulChoice, resolve_matmul
from .augment import yaw_images
from .checkpoint import (
    CheckpointError,
    atomic_write_text,
    load_checkpoint,
    save_checkpoint,
)
from .model import HAM, HamConfig, ham_loss
from .paths import metrics_path
from .resume import (
    ResumeError,
    TrainingInterrupted,
    comparable,
    dataset_digest,
    fingerprint,
    load_resume,
    resume_path,
    save_resume,
)
from .rollouts import evaluate_policy
from .train_config import TrainConfig


class EpisodeSource(Protocol):
    """Where a training batch's glances come from instead of the table (an environment).

    `begin` gets the trainer's label draw (drawn as without a source, so its generator stays
    in step) and returns the labels the batch really has; the source is then the sensor.
    """

    def begin(self, labels: torch.Tensor) -> torch.Tensor: ...

    def __call__(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor: ...


class Trainer:
    """One model, its optimiser and its schedule; `step()` is one REINFORCE update.

    `source` (optional): an `EpisodeSource` that serves the glances, e.g. the cached
    environment (`ham_learning.envs.ham_env_training`); without one, the table does.
    """

    def __init__(self, table: GlanceTable, model_cfg: HamConfig, tc: TrainConfig,
                 source: EpisodeSource | None = None) -> None:
        if model_cfg.classes != table.classes:
            raise ValueError(f"model has {model_cfg.classes} classes, dataset {table.classes}")
        torch.set_num_threads(tc.threads)
        # Denormal floats (tiny squared gradients in Adam's second moment) cost ~20x per
        # operation on x86: measured 13.9 ms vs 0.7 ms for one Adam step with them. Flush
        # them to zero in the training process (they are far below anything that matters).
        torch.set_flush_denormal(True)
        torch.manual_seed(tc.seed)
        if source is not None and (tc.jitter_x or tc.jitter_yaw_deg or tc.augment().on):
            raise ValueError("training.jitter_x, jitter_yaw_deg and noise_* apply to the "
                             "dataset table's glances, not to an episode source's")
        self.table, self.tc, self.source = table, tc, source
        self.gen = torch.Generator().manual_seed(tc.seed)
        self.augment = tc.augment()
        self._shift: torch.Tensor | None = None  # this batch's placement offsets (jitter_x)
        self._yaw: torch.Tensor | None = None  # and yaws (rad, jitter_yaw_deg)
        self.model = HAM(model_cfg)
        params = self.model.parameters()
        if tc.optimizer == "sgd":
            self.opt = torch.optim.SGD(params, lr=tc.lr, momentum=tc.momentum, nesterov=True)
        elif tc.optimizer == "adam":
            self.opt = torch.optim.Adam(params, lr=tc.lr, fused=True)  # one kernel, not ~20
        else:
            self.opt = torch.optim.RMSprop(params, lr=tc.lr)
        self.step_count = 0
        # `auto` resolved once, on the CPU this trainer runs on (ham_learning.arithmetic)
        self.matmul: MatmulChoice = resolve_matmul(tc.matmul)

    def sensor(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        at = pose
        if self._shift is not None:
            at = torch.stack((pose[:, 0] + self._shift, pose[:, 1]), dim=1)
        if not (self.augment.on or self._yaw is not None):
            return self.table.lookup(labels, at)
        raw = self.table.lookup_raw(labels, at)
        if self._yaw is not None:
            raw = yaw_images(raw, pose[:, 1] * PHI_SCALE, self._yaw)
        if self.augment.on:
            raw = self.augment(raw, self.gen)
        return normalise_pressure(raw)

    def state_dict(self) -> dict[str, Any]:
        """Everything the next steps depend on: the step (the learning rate is a function of
        it), weights, optimiser state and both generators (the batches' and torch's global
        one), as tensors and plain values (loadable with `weights_only=True`)."""
        return {"step": self.step_count, "model": self.model.state_dict(),
                "optimizer": self.opt.state_dict(), "generator": self.gen.get_state(),
                "torch_rng": torch.get_rng_state()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.model.load_state_dict(state["model"], strict=True)
        self.opt.load_state_dict(state["optimizer"])
        self.gen.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        self.step_count = int(state["step"])

    def lr(self) -> float:
        tc = self.tc
        return max(tc.lr * tc.lr_decay ** (self.step_count // tc.lr_decay_steps), tc.lr_min)

    def step(self) -> dict[str, float]:
        tc, model = self.tc, self.model
        model.train()
        for g in self.opt.param_groups:
            g["lr"] = self.lr()
        labels = torch.randint(0, self.table.classes, (tc.batch_size,), generator=self.gen)
        sensor = self.sensor
        if tc.jitter_x:
            self._shift = (torch.rand(tc.batch_size, generator=self.gen) * 2 - 1) * tc.jitter_x
        if tc.jitter_yaw_deg:
            self._yaw = ((torch.rand(tc.batch_size, generator=self.gen) * 2 - 1)
                         * math.radians(tc.jitter_yaw_deg))
        if self.source is not None:
            labels, sensor = self.source.begin(labels), self.source
        ep = model.rollout(sensor, labels, tc.glances, random_policy=tc.random_policy,
                           generator=self.gen, gradient=tc.gradient,
                           matmul=self.matmul.dtype)
        losses = ham_loss(ep, labels, random_policy=tc.random_policy,
                          reinforce_weight=tc.reinforce_weight,
                          baseline_weight=tc.baseline_weight, reduction=tc.loss_reduction)
        self.opt.zero_grad(set_to_none=True)
        losses.total.backward()
        self.opt.step()
        self.step_count += 1
        return {"loss": losses.total.item(), "nll": losses.nll.item(),
                "reward": losses.reward.item()}

    def evaluate(self, batches: int | None = None, seed: int = 12345,
                 matmul: str = "float32") -> dict[str, Any]:
        return evaluate_policy(self.model, self.table, self.tc.glances, self.tc.random_policy,
                               self.tc.batch_size, batches or self.tc.eval_batches, seed,
                               matmul=matmul)



@contextlib.contextmanager
def sigint_flag(on_interrupt: Callable[[], None] | None = None) -> Iterator[Callable[[], bool]]:
    """While active (main thread only), the first SIGINT sets a flag (read with the yielded
    callable) and calls `on_interrupt`; a second one raises KeyboardInterrupt at once."""
    flag = [False]
    if threading.current_thread() is not threading.main_thread():
        yield lambda: flag[0]
        return

    def handler(signum: int, frame: Any) -> None:
        if flag[0]:
            raise KeyboardInterrupt
        flag[0] = True
        if on_interrupt is not None:
            on_interrupt()

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield lambda: flag[0]
    finally:
        signal.signal(signal.SIGINT, previous)


def train(ds: GlanceDataset, model_cfg: HamConfig, tc: TrainConfig, out: Path | None,
          progress: bool = True, *, restart: bool = False,
          stop: Callable[[], bool] | None = None,
          on_step: Callable[[int, dict[str, float], float, dict | None], None] | None = None
          ) -> dict[str, Any]:
    """Train one model; write its checkpoint and metrics next to `out` (if given).

    `on_step(step, stats, running_reward, last_evaluation)` is called after every step (the
    agent's train action publishes its feedback from it).

    With `out`, training resumes from `resume_path(out)` if there is one (`restart`
    deletes it first; ResumeError if it is damaged or of other inputs), writes it at every
    evaluation, and removes it once the checkpoint is written. A SIGINT (main thread), or
    `stop()` returning true, ends the run between two steps: the state goes to the resume
    file and TrainingInterrupted is raised.
    """
    from tqdm import tqdm

    fp = fingerprint(dataset_digest(ds), model_cfg, tc)
    resume = resume_path(Path(out)) if out is not None else None
    trainer = Trainer(GlanceTable(ds), model_cfg, tc)
    curve: list[dict[str, Any]] = []
    running, train_s, wall0 = 0.0, 0.0, 0.0
    if resume is not None and restart:
        resume.unlink(missing_ok=True)
    if resume is not None and resume.exists():
        blob = load_resume(resume, fp)
        try:
            trainer.load_state_dict(blob["trainer"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise ResumeError(f"{resume}: resume state does not fit the model ({exc}); "
                              f"delete it or rerun with --restart") from exc
        curve, running = blob["curve"], blob["running"]
        train_s, wall0 = blob["train_seconds"], blob["wall_seconds"]
        print(f"ham_train: {Path(out).name}: resuming from step {trainer.step_count} "
              f"({resume})", flush=True)
    t0 = time.perf_counter() - wall0
    label = f"{'random' if tc.random_policy else 'ham'} {tc.glances} glances"
    bar = tqdm(total=tc.steps, initial=trainer.step_count, desc=label, unit="step",
               disable=not progress, dynamic_ncols=True, smoothing=0.1)
    with sigint_flag() as interrupted, contextlib.closing(bar):
        for s in range(trainer.step_count + 1, tc.steps + 1):
            if interrupted() or (stop is not None and stop()):
                done = trainer.step_count
                if resume is not None and done > 0:
                    save_resume(resume, fp, trainer.state_dict(), curve, running, train_s,
                                 time.perf_counter() - t0)
                raise TrainingInterrupted(done, str(resume) if resume and done else None)
            t_step = time.perf_counter()
            stats = trainer.step()
            train_s += time.perf_counter() - t_step
            running = 0.98 * running + 0.02 * stats["reward"] if s > 1 else stats["reward"]
            bar.update(1)
            if s % tc.eval_every == 0 or s == tc.steps:
                # the learning curve in the training's matmul dtype, the final model in
                # float32 (what ham_eval reports)
                mm = "float32" if s == tc.steps else trainer.matmul.dtype
                ev = trainer.evaluate(matmul=mm)
                curve.append({"step": s, **ev, "matmul": mm, "lr": trainer.lr(),
                              "loss": stats["loss"], "train_reward": running,
                              "wall_s": time.perf_counter() - t0})
                bar.set_postfix(acc=f"{ev['accuracy']:.3f}", lr=f"{trainer.lr():.1e}")
                if resume is not None and s < tc.steps:
                    save_resume(resume, fp, trainer.state_dict(), curve, running, train_s,
                                 time.perf_counter() - t0)
            if on_step is not None:
                on_step(s, stats, running, curve[-1] if curve else None)
    final = curve[-1]
    metrics = {"policy": "random" if tc.random_policy else "learned", "glances": tc.glances,
               "training": asdict(tc), "model": model_cfg.to_dict(),
               "dataset": {"sha256": dataset_digest(ds), "objects": list(ds.objects),
                           "entries": ds.size},
               "train_seconds": train_s, "wall_seconds": time.perf_counter() - t0,
               "steps_per_second": tc.steps / train_s, "final": final, "curve": curve,
               "torch": torch.__version__, "arithmetic": trainer.matmul.to_dict(),
               "fingerprint": fp}
    if out is not None:
        meta = {k: metrics[k] for k in ("policy", "glances", "dataset", "train_seconds")}
        meta.update(step=tc.steps, accuracy=final["accuracy"], objects=list(ds.objects),
                    training=asdict(tc), fingerprint=fp)
        atomic_write_text(metrics_path(out), json.dumps(metrics, indent=1))
        save_checkpoint(out, trainer.model, meta)
        if resume is not None:
            resume.unlink(missing_ok=True)
    metrics["model_obj"] = trainer.model
    return metrics


def finished_metrics(ckpt: Path, fp: Mapping[str, Any]) -> dict[str, Any] | None:
    """The metrics of a finished model at `ckpt` trained with fingerprint `fp`, or None
    (no checkpoint, no metrics, either damaged, or other inputs)."""
    try:
        _, meta = load_checkpoint(ckpt)
        m = json.loads(metrics_path(ckpt).read_text())
    except (CheckpointError, OSError, ValueError):
        return None
    fp = json.loads(json.dumps(fp))  # as the metrics file has it (tuples -> lists)
    if (comparable(meta.get("fingerprint")) != fp or not isinstance(m, dict)
            or comparable(m.get("fingerprint")) != fp):
        return None
    return m


def summary_line(out: Path, m: dict) -> str:
    """One trained model's line: accuracy, steps, time, rate, arithmetic."""
    return (f"ham_train: {out.name}: accuracy {m['final']['accuracy']:.4f} after "
            f"{m['training']['steps']} steps ({m['train_seconds']:.1f} s, "
            f"{m['steps_per_second']:.1f} steps/s, matmul {m['arithmetic']['dtype']})")
