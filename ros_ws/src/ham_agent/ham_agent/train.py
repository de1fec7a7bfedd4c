"""Training and offline evaluation of the HAM on the cached dataset (REINFORCE + NLL).

    ham_train --glances 4                    # one model -> models/ham_g4.pt (+ .metrics.json)
    ham_train --all                          # 1..10 glances, learned and random-pose policies
    ham_train --glances 4 --random-policy    # the random-pose baseline of the same architecture
    ham_train --glances 2 4 --jobs 2         # several models, in parallel processes
    ham_train --all --ray auto               # one Ray task per model on this machine's
                                             # cluster (or --ray HEAD:PORT): train_ray.py
    ham_train --glances 3 --noise 0.02,4,0.1 --out DIR  # through tactile defects (augment.py)
    ham_train --glances 1 --jitter-x 0.1 --jitter-yaw 5 --out DIR  # for placements off by
                                             # +-1 cm along x and +-5 deg (augment.py)

Every `eval_every` steps the current policy is evaluated on `eval_batches` batches in which
every object appears equally often (the paper's protocol; poses sampled from the policy, with
their own fixed seed so evaluations are comparable), reporting the accuracy after each glance.

Interrupted runs resume: see EPILOG (`ham_train --help`) and `train`.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import torch
import yaml

from .arithmetic import SETTINGS as MATMUL_SETTINGS
from .arithmetic import MatmulChoice, resolve_matmul
from .augment import MAX_YAW_DEG, TactileAugment, yaw_images
from .checkpoint import (
    CheckpointError,
    atomic_save,
    atomic_write_text,
    load_checkpoint,
    save_checkpoint,
)
from .dataset import DatasetError, GlanceDataset, load_dataset
from .lookup import PHI_SCALE, GlanceTable, normalise_pressure
from .model import GRADIENT_MODES, HAM, HamConfig, ham_loss
from .paths import (
    default_dataset_path,
    default_models_dir,
    metrics_path,
    model_name,
    share_path,
)
from .rollouts import evaluate_policy


@dataclass(frozen=True)
class TrainConfig:
    glances: int = 10
    steps: int = 5000
    batch_size: int = 64
    optimizer: str = "adam"
    lr: float = 1e-3
    momentum: float = 0.9
    lr_decay: float = 0.97
    lr_decay_steps: int = 200
    lr_min: float = 1e-6
    reinforce_weight: float = 1.0
    baseline_weight: float = 1.0
    loss_reduction: str = "sum"
    random_policy: bool = False
    eval_every: int = 250
    eval_batches: int = 100
    threads: int = 1
    gradient: str = "last_glance"
    matmul: str = "auto"  # auto | float32 | bfloat16: ham_agent.arithmetic
    seed: int = 0
    # tactile augmentation (ham_agent.augment, the simulator's `noise` defects): off at 0
    noise_tactile_std: float = 0.0
    noise_dead_taxels: int = 0
    noise_gain_std: float = 0.0
    # placement jitter along the zone's x axis (x units: 0.1 = 1 cm at half_width 0.1 m): each
    # episode's glances read the grid at x + d, d ~ U(-jitter_x, jitter_x) drawn once per
    # episode, as if its object lay off-centre
    jitter_x: float = 0.0
    # placement yaw (deg): each episode's object turned by U(-jitter_yaw_deg, jitter_yaw_deg),
    # its images made from the grid's by ham_agent.augment.yaw_images
    jitter_yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        for f in ("glances", "steps", "batch_size", "lr_decay_steps", "eval_every",
                  "eval_batches", "threads"):
            if int(getattr(self, f)) < 1:
                raise ValueError(f"training.{f} must be >= 1, got {getattr(self, f)}")
        if self.optimizer not in ("sgd", "adam", "rmsprop"):
            raise ValueError(f"training.optimizer must be sgd, adam or rmsprop, "
                             f"got {self.optimizer!r}")
        if self.loss_reduction not in ("sum", "mean"):
            raise ValueError(f"training.loss_reduction must be sum or mean, "
                             f"got {self.loss_reduction!r}")
        if self.gradient not in GRADIENT_MODES:
            raise ValueError(f"training.gradient must be {' or '.join(GRADIENT_MODES)}, "
                             f"got {self.gradient!r}")
        if self.matmul not in MATMUL_SETTINGS:
            raise ValueError(f"training.matmul must be {', '.join(MATMUL_SETTINGS)}, "
                             f"got {self.matmul!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"training.lr must be > 0, got {self.lr}")
        self.augment()  # validates the noise_* fields
        if not (math.isfinite(self.jitter_x) and 0.0 <= self.jitter_x <= 0.5):
            raise ValueError(f"training.jitter_x must be in [0, 0.5] (zone x units), got "
                             f"{self.jitter_x}")
        if not (math.isfinite(self.jitter_yaw_deg)
                and 0.0 <= self.jitter_yaw_deg <= MAX_YAW_DEG):
            raise ValueError(f"training.jitter_yaw_deg must be in [0, {MAX_YAW_DEG:g}] deg, "
                             f"got {self.jitter_yaw_deg}")

    def augment(self) -> TactileAugment:
        return TactileAugment(self.noise_tactile_std, self.noise_dead_taxels,
                              self.noise_gain_std)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], **overrides: Any) -> TrainConfig:
        """`training`, then the `per_model` keys of the model it names (its glance count and
        policy), then the `overrides` that are not None (a command line's)."""
        known = {f.name for f in fields(cls)}
        t = dict(cfg.get("training", {}))
        extra = set(t) - known
        if extra:
            raise ValueError(f"unknown training keys {sorted(extra)}")
        given = {k: v for k, v in overrides.items() if v is not None}
        per_model = per_model_keys(cfg, known)
        name = model_name(int(given.get("glances", t.get("glances", cls.glances))),
                          bool(given.get("random_policy", t.get("random_policy", False))))
        t.update(per_model.get(name.removesuffix(".pt"), {}))
        t.update(given)
        return cls(**t)


PER_MODEL_NAME = re.compile(r"(ham|random)_g(0[1-9]|10)")


def per_model_keys(cfg: Mapping[str, Any], known: set[str]) -> dict[str, dict[str, Any]]:
    """ham.yaml's `per_model` section, validated: model name (ham_gNN / random_gNN, as in
    models/) -> the training keys that differ for that model alone."""
    section = cfg.get("per_model") or {}
    if not isinstance(section, Mapping):
        raise ValueError(f"per_model must map model names to training keys, got {section!r}")
    for name, keys in section.items():
        if not PER_MODEL_NAME.fullmatch(str(name)):
            raise ValueError(f"per_model: {name!r} is not a model name (ham_gNN or random_gNN, "
                             f"NN in 01..10)")
        if not isinstance(keys, Mapping):
            raise ValueError(f"per_model.{name} must map training keys to values, got {keys!r}")
        bad = set(keys) - (known - {"glances", "random_policy"})
        if bad:
            raise ValueError(f"per_model.{name}: unknown or fixed training keys {sorted(bad)} "
                             f"(the name fixes glances and random_policy)")
    return {str(k): dict(v) for k, v in section.items()}


def load_config(path: str | Path | None = None) -> dict[str, Any]:
    return yaml.safe_load(Path(path or share_path("config", "ham.yaml")).read_text())


def dataset_digest(ds: GlanceDataset) -> str:
    return str(ds.metadata.get("content_sha256") or hashlib.sha256(
        ds.pressure.tobytes()).hexdigest())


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
    environment (`ham_agent.envs.ham_env_training`); without one, the table does.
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
        # `auto` resolved once, on the CPU this trainer runs on (ham_agent.arithmetic)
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


RESUME_FORMAT = "ham-train-resume"
RESUME_VERSION = 1


class ResumeError(ValueError):
    """A resume file that cannot be used: damaged, or of a run with other inputs."""


class TrainingInterrupted(Exception):
    """Training stopped by a Ctrl-C (or `stop`) between two steps; the resume file (if any)
    holds the state after `step`."""

    def __init__(self, step: int, resume: str | None) -> None:
        super().__init__(step, resume)
        self.step, self.resume = step, resume

    def __str__(self) -> str:
        return f"interrupted at step {self.step}; rerun the same command to resume"


def resume_path(ckpt: Path) -> Path:
    return ckpt.with_suffix(".resume")


ARITHMETIC_FIELDS = ("matmul",)
AUGMENT_FIELDS = ("noise_tactile_std", "noise_dead_taxels", "noise_gain_std", "jitter_x",
                  "jitter_yaw_deg")


def fingerprint(dataset_sha256: str, model_cfg: HamConfig, tc: TrainConfig) -> dict[str, Any]:
    """What a run's result depends on: a resume file or a finished checkpoint is only used
    by a run with the same fingerprint."""
    # augmentation fields at 0 (off) are left out: models trained before they existed match;
    # the matmul dtype is arithmetic, not an input (ham_agent.arithmetic): left out too
    training = {k: v for k, v in asdict(tc).items()
                if k not in ARITHMETIC_FIELDS and not (k in AUGMENT_FIELDS and not v)}
    return {"dataset_sha256": dataset_sha256, "model": model_cfg.to_dict(),
            "training": training, "torch": str(torch.__version__)}


def comparable(fp: Any) -> Any:
    """A stored fingerprint as `fingerprint` makes it now: files written when it still held
    the matmul dtype match a run that differs only in that."""
    if not (isinstance(fp, Mapping) and isinstance(fp.get("training"), Mapping)):
        return fp
    training = {k: v for k, v in fp["training"].items() if k not in ARITHMETIC_FIELDS}
    return {**fp, "training": training}


def _differences(old: Any, new: Mapping[str, Any], prefix: str = "") -> list[str]:
    if not isinstance(old, Mapping):
        return [f"{prefix or 'fingerprint'}: {old!r} in the file"]
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "(none)"), new.get(k, "(none)")
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += _differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: {a!r} in the file, {b!r} now")
    return out


def load_resume(path: Path, fp: Mapping[str, Any]) -> dict[str, Any]:
    """The resume file at `path`, checked (format, fingerprint `fp`, keys); ResumeError
    naming the file otherwise."""
    hint = "delete it or rerun with --restart"
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # zip/pickle errors of a truncated or foreign file
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        raise ResumeError(f"{path}: not a loadable resume file ({why}); {hint}") from exc
    if not isinstance(blob, dict) or blob.get("format") != RESUME_FORMAT:
        raise ResumeError(f"{path}: not a {RESUME_FORMAT} file; {hint}")
    if blob.get("version") != RESUME_VERSION:
        raise ResumeError(f"{path}: resume file version {blob.get('version')!r} != "
                          f"{RESUME_VERSION}; {hint}")
    diff = _differences(comparable(blob.get("fingerprint")), fp)
    if diff:
        raise ResumeError(f"{path}: resume file of a run with other inputs "
                          f"({'; '.join(diff)}); rerun with --restart to discard it")
    st = blob.get("trainer")
    ok = (isinstance(st, dict) and isinstance(st.get("step"), int)
          and 0 < st["step"] < fp["training"]["steps"]
          and all(k in st for k in ("model", "optimizer", "generator", "torch_rng"))
          and isinstance(blob.get("curve"), list)
          and all(isinstance(blob.get(k), float)
                  for k in ("running", "train_seconds", "wall_seconds")))
    if not ok:
        raise ResumeError(f"{path}: resume file malformed; {hint}")
    return blob


def _save_resume(path: Path, fp: Mapping[str, Any], trainer: Trainer, curve: list,
                 running: float, train_s: float, wall_s: float) -> None:
    atomic_save({"format": RESUME_FORMAT, "version": RESUME_VERSION, "fingerprint": dict(fp),
                 "trainer": trainer.state_dict(), "curve": curve, "running": float(running),
                 "train_seconds": float(train_s), "wall_seconds": float(wall_s)}, path)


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
                    _save_resume(resume, fp, trainer, curve, running, train_s,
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
                    _save_resume(resume, fp, trainer, curve, running, train_s,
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


_STOP: Any = None  # a worker's multiprocessing Event: the parent was interrupted


def _worker_init(stop: Any) -> None:
    global _STOP
    _STOP = stop
    # idle workers ignore Ctrl-C; the parent sets `stop`, a training worker also catches it
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _train_job(ds: GlanceDataset, model_cfg: HamConfig, tc: TrainConfig, out: Path,
               restart: bool) -> dict:
    """One model in a worker process (no per-step bar: several run at once)."""
    if _STOP is not None and _STOP.is_set():
        return {"not_started": True}
    m = train(ds, model_cfg, tc, out, progress=False, restart=restart,
              stop=_STOP.is_set if _STOP is not None else None)
    m.pop("model_obj")
    return m


def _line(out: Path, m: dict) -> str:
    return (f"ham_train: {out.name}: accuracy {m['final']['accuracy']:.4f} after "
            f"{m['training']['steps']} steps ({m['train_seconds']:.1f} s, "
            f"{m['steps_per_second']:.1f} steps/s, matmul {m['arithmetic']['dtype']})")


EPILOG = """interrupting and resuming:
  At every evaluation (training.eval_every steps) and at a Ctrl-C the training state is
  written to <checkpoint stem>.resume beside the checkpoint (e.g. models/ham_g04.resume).
  Ctrl-C stops between two steps ("interrupted at step N"); the same command run again
  resumes each model from its resume file and ends with the weights and learning curve of
  an uninterrupted run. A resume file of other inputs (dataset, model or training config,
  torch version) is refused; --restart discards it. Models whose checkpoint and metrics
  were made with the same inputs are skipped (--restart retrains them), so a rerun of
  --all (make models) after an interrupt only finishes what was left.

on a Ray cluster (--ray ADDRESS; auto: the one `ray start` made on this machine):
  The models left to train (after the same checks; with none left the cluster is not
  joined) run as Ray tasks, one per model (training.threads CPUs each, as many at once as
  the cluster has room for); --jobs does not apply and is refused. Each task gets the
  dataset and this machine's resume file of its model, if any; its checkpoint and metrics
  (or, on Ctrl-C, its resume file) come back and are written here where a local run writes
  them, so a local rerun finds them finished or resumes them. training.matmul auto is
  resolved on each worker's CPU. A task whose node is lost runs again from the same inputs
  (the same result). Ctrl-C stops the running tasks between two steps and keeps their
  state; a second one cancels at once.
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ham_train", description=__doc__.split("\n")[0],
                                     epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default=None, help="dataset file (default: shipped)")
    parser.add_argument("--config", default=None, help="ham.yaml (default: installed)")
    parser.add_argument("--glances", type=int, nargs="+", default=None,
                        help="glance count(s) to train (several: --out is a directory)")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--random-policy", action="store_true", default=None)
    parser.add_argument("--gradient", choices=GRADIENT_MODES, default=None,
                        help="training.gradient: full | last_glance (default: ham.yaml)")
    parser.add_argument("--matmul", choices=MATMUL_SETTINGS, default=None,
                        help="training.matmul: auto (bfloat16 only on CPUs with native bf16 "
                             "matrix units) | float32 | bfloat16 (default: ham.yaml)")
    parser.add_argument("--all", action="store_true",
                        help="train 1..10 glances with the learned and the random policy")
    parser.add_argument("--out", default=None,
                        help="checkpoint file (one model) or directory (several); default: "
                             "the package's models/")
    parser.add_argument("--jobs", type=int, default=1,
                        help="models trained in parallel processes (one CPU thread each); "
                             "not with --ray")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="train the models as Ray tasks on the cluster at ADDRESS (auto: "
                             "this machine's), one per model; files written here as a local "
                             "run writes them")
    parser.add_argument("--restart", action="store_true",
                        help="discard resume files and retrain finished models: start over")
    parser.add_argument("--noise", default=None, metavar="TACTILE_STD,DEAD_TAXELS,GAIN_STD",
                        help="train through these tactile defects (the simulator's world.yaml "
                             "noise; ham_agent.augment), drawn afresh per glance")
    parser.add_argument("--jitter-x", type=float, default=None, metavar="X_UNITS",
                        help="train for objects placed off-centre along the zone's x axis "
                             "(x units: 0.1 = 1 cm), one offset per episode")
    parser.add_argument("--jitter-yaw", type=float, default=None, metavar="DEG",
                        help="train for objects turned by up to this yaw (deg), one per "
                             "episode (ham_agent.augment.yaw_images)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.ray is not None and args.jobs != 1:
        parser.error("--jobs does not apply with --ray: the cluster runs one task per model, "
                     "as many at once as it has CPUs for")
    noise: dict[str, Any] = {}
    if args.noise is not None:
        try:
            std, dead, gain = args.noise.split(",")
            noise = {"noise_tactile_std": float(std), "noise_dead_taxels": int(dead),
                     "noise_gain_std": float(gain)}
        except ValueError:
            parser.error(f"--noise must be TACTILE_STD,DEAD_TAXELS,GAIN_STD, got {args.noise!r}")
    try:
        cfg = load_config(args.config)
        model_cfg = HamConfig.from_config(cfg)
        ds = load_dataset(args.dataset or default_dataset_path())
        jobs = ([(n, r) for r in (False, True) for n in range(1, 11)] if args.all
                else [(n, args.random_policy) for n in dict.fromkeys(args.glances or [None])])
        tcs = [TrainConfig.from_config(cfg, glances=n, steps=args.steps, seed=args.seed,
                                       random_policy=r, gradient=args.gradient,
                                       matmul=args.matmul, jitter_x=args.jitter_x,
                                       jitter_yaw_deg=args.jitter_yaw, **noise)
               for n, r in jobs]
    except (DatasetError, ValueError, OSError) as exc:
        print(f"ham_train: error: {exc}", file=sys.stderr)
        return 2
    several = len(tcs) > 1
    for setting in dict.fromkeys(tc.matmul for tc in tcs):
        choice = resolve_matmul(setting)
        where = "; on --ray each worker resolves it on its own CPU" if args.ray else ""
        print(f"ham_train: matmul {choice.dtype} ({choice.reason}{where})", flush=True)
    out_dir = Path(args.out) if args.out and (several or Path(args.out).is_dir()) \
        else default_models_dir()

    def target(tc: TrainConfig) -> Path:
        if args.out and not several and not Path(args.out).is_dir():
            return Path(args.out)
        return out_dir / model_name(tc.glances, tc.random_policy)

    # before any training: skip what is finished, refuse resume files of other inputs
    digest = dataset_digest(ds)
    todo = []
    for tc in tcs:
        fp, out = fingerprint(digest, model_cfg, tc), target(tc)
        done = None if args.restart else finished_metrics(out, fp)
        if done is not None:
            with contextlib.suppress(ResumeError, OSError):
                load_resume(resume_path(out), fp)  # a stale one of this very run
                resume_path(out).unlink()
            print(f"ham_train: {out.name}: already trained with these inputs (accuracy "
                  f"{done['final']['accuracy']:.4f} after {done['training']['steps']} steps); "
                  f"skipped (--restart retrains)", flush=True)
            continue
        if not args.restart and resume_path(out).exists():
            try:
                load_resume(resume_path(out), fp)
            except ResumeError as exc:
                print(f"ham_train: error: {exc}", file=sys.stderr)
                return 2
        todo.append(tc)

    stopped: list[str] = []
    errors: list[str] = []
    try:
        if args.ray is not None and todo:
            from haptic_common.ray_cluster import ClusterError

            from .train_ray import train_on_ray

            try:
                train_on_ray(args.ray, ds, model_cfg, todo, target, args.restart,
                             not args.no_progress, stopped, errors)
            except ClusterError as exc:
                print(f"ham_train: error: {exc}", file=sys.stderr)
                return 2
        elif args.jobs > 1 and len(todo) > 1:
            _run_pool(args.jobs, ds, model_cfg, todo, target, args.restart, stopped)
        else:
            for i, tc in enumerate(todo):
                try:
                    m = train(ds, model_cfg, tc, target(tc), progress=not args.no_progress,
                              restart=args.restart)
                except TrainingInterrupted as exc:
                    stopped.append(f"ham_train: {target(tc).name}: {exc}")
                    if todo[i + 1:]:
                        stopped.append("ham_train: not started: " + ", ".join(
                            target(t).name for t in todo[i + 1:]))
                    break
                print(_line(target(tc), m), flush=True)
    except ResumeError as exc:
        print(f"ham_train: error: {exc}", file=sys.stderr)
        return 2
    if errors:
        print("\n".join(errors + stopped), file=sys.stderr)
        return 1
    if stopped:
        print("\n".join(stopped), file=sys.stderr)
        if several:
            print("ham_train: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    if args.all:
        from .evaluate import evaluate_dir, results_table

        table = results_table(evaluate_dir(out_dir, GlanceTable(ds)))
        (out_dir / "summary.md").write_text(table + "\n")
        print(table)
    return 0


def _run_pool(jobs: int, ds: GlanceDataset, model_cfg: HamConfig, tcs: list[TrainConfig],
              target: Callable[[TrainConfig], Path], restart: bool, stopped: list[str]) -> None:
    """Train `tcs` in `jobs` worker processes. A Ctrl-C sets the workers' stop event: each
    running model writes its resume file and stops, the ones not started do not start;
    their lines go to `stopped`."""
    import concurrent.futures as cf
    import multiprocessing as mp

    from tqdm import tqdm

    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    tcs = sorted(tcs, key=lambda tc: -tc.glances)  # longest first: the pool stays busy
    error: ResumeError | None = None
    waiting: list[str] = []
    with sigint_flag(stop.set), \
            cf.ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_worker_init,
                                   initargs=(stop,)) as pool:
        futs = {pool.submit(_train_job, ds, model_cfg, tc, target(tc), restart): tc
                for tc in tcs}
        with tqdm(total=len(futs), desc="models", unit="model") as bar:
            for fut in cf.as_completed(futs):
                name = target(futs[fut]).name
                try:
                    m = fut.result()
                except TrainingInterrupted as exc:
                    stopped.append(f"ham_train: {name}: {exc}")
                    continue
                except ResumeError as exc:
                    error = error or exc
                    continue
                if m.get("not_started"):
                    waiting.append(name)
                    continue
                bar.write(_line(target(futs[fut]), m))
                bar.update(1)
    if waiting:
        stopped.append(f"ham_train: not started: {', '.join(sorted(waiting))}")
    if error is not None:
        raise error


if __name__ == "__main__":
    sys.exit(main())
