"""Training and offline evaluation of the HAM on the cached dataset (REINFORCE + NLL).

    ham_train --glances 4                    # one model -> models/ham_g4.pt (+ .metrics.json)
    ham_train --all                          # 1..10 glances, learned and random-pose policies
    ham_train --glances 4 --random-policy    # the random-pose baseline of the same architecture

Every `eval_every` steps the current policy is evaluated on `eval_batches` batches in which
every object appears equally often (the paper's protocol; poses sampled from the policy, with
their own fixed seed so evaluations are comparable), reporting the accuracy after each glance.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import torch
import yaml

from .checkpoint import save_checkpoint
from .dataset import DatasetError, GlanceDataset, load_dataset
from .lookup import GlanceTable
from .model import GRADIENT_MODES, HAM, MATMUL_DTYPES, HamConfig, ham_loss
from .paths import default_dataset_path, default_models_dir, share_path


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
    matmul: str = "bfloat16"
    seed: int = 0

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
        if self.matmul not in MATMUL_DTYPES:
            raise ValueError(f"training.matmul must be {' or '.join(MATMUL_DTYPES)}, "
                             f"got {self.matmul!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"training.lr must be > 0, got {self.lr}")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], **overrides: Any) -> TrainConfig:
        t = dict(cfg.get("training", {}))
        extra = set(t) - {f.name for f in fields(cls)}
        if extra:
            raise ValueError(f"unknown training keys {sorted(extra)}")
        t.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**t)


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
        self.table, self.tc, self.source = table, tc, source
        self.gen = torch.Generator().manual_seed(tc.seed)
        self.model = HAM(model_cfg)
        params = self.model.parameters()
        if tc.optimizer == "sgd":
            self.opt = torch.optim.SGD(params, lr=tc.lr, momentum=tc.momentum, nesterov=True)
        elif tc.optimizer == "adam":
            self.opt = torch.optim.Adam(params, lr=tc.lr, fused=True)  # one kernel, not ~20
        else:
            self.opt = torch.optim.RMSprop(params, lr=tc.lr)
        self.step_count = 0

    def sensor(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        return self.table.lookup(labels, pose)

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
        if self.source is not None:
            labels, sensor = self.source.begin(labels), self.source
        ep = model.rollout(sensor, labels, tc.glances, random_policy=tc.random_policy,
                           generator=self.gen, gradient=tc.gradient, matmul=tc.matmul)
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
    else:
        runs = [(labels, model.rollout(sensor, labels, glances, random_policy=random_policy,
                                       generator=gen, every_glance=True,
                                       matmul=matmul).log_probs_by_glance)
                for _ in range(batches)]
    correct = torch.zeros(glances)
    per_class = torch.zeros(n_cls)
    for lab, lpg in runs:
        hit = lpg.argmax(-1) == lab[:, None]  # (B, T)
        correct += hit.float().sum(0)
        per_class.index_add_(0, lab, hit[:, -1].float())
    total = batches * b
    by_glance = (correct / total).tolist()
    return {"accuracy": by_glance[-1], "accuracy_by_glance": by_glance,
            "accuracy_per_object": (per_class / (total / n_cls)).tolist(), "episodes": total}


def train(ds: GlanceDataset, model_cfg: HamConfig, tc: TrainConfig, out: Path | None,
          progress: bool = True) -> dict[str, Any]:
    """Train one model; write its checkpoint and metrics next to `out` (if given)."""
    from tqdm import tqdm

    trainer = Trainer(GlanceTable(ds), model_cfg, tc)
    curve: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    train_s = 0.0
    label = f"{'random' if tc.random_policy else 'ham'} {tc.glances} glances"
    bar = tqdm(total=tc.steps, desc=label, unit="step", disable=not progress,
               dynamic_ncols=True, smoothing=0.1)
    running = 0.0
    for s in range(1, tc.steps + 1):
        t_step = time.perf_counter()
        stats = trainer.step()
        train_s += time.perf_counter() - t_step
        running = 0.98 * running + 0.02 * stats["reward"] if s > 1 else stats["reward"]
        bar.update(1)
        if s % tc.eval_every == 0 or s == tc.steps:
            # the learning curve in the training's matmul dtype, the final model in float32
            # (what the agent runs and ham_eval reports)
            mm = "float32" if s == tc.steps else tc.matmul
            ev = trainer.evaluate(matmul=mm)
            curve.append({"step": s, **ev, "matmul": mm, "lr": trainer.lr(), "loss": stats["loss"],
                          "train_reward": running, "wall_s": time.perf_counter() - t0})
            bar.set_postfix(acc=f"{ev['accuracy']:.3f}", lr=f"{trainer.lr():.1e}")
    bar.close()
    final = curve[-1]
    metrics = {"policy": "random" if tc.random_policy else "learned", "glances": tc.glances,
               "training": asdict(tc), "model": model_cfg.to_dict(),
               "dataset": {"sha256": dataset_digest(ds), "objects": list(ds.objects),
                           "entries": ds.size},
               "train_seconds": train_s, "wall_seconds": time.perf_counter() - t0,
               "steps_per_second": tc.steps / train_s, "final": final, "curve": curve,
               "torch": torch.__version__}
    if out is not None:
        meta = {k: metrics[k] for k in ("policy", "glances", "dataset", "train_seconds")}
        meta.update(step=tc.steps, accuracy=final["accuracy"], objects=list(ds.objects),
                    training=asdict(tc))
        save_checkpoint(out, trainer.model, meta)
        metrics_path(out).write_text(json.dumps(metrics, indent=1))
    metrics["model_obj"] = trainer.model
    return metrics


def metrics_path(ckpt: Path) -> Path:
    return ckpt.with_suffix(".metrics.json")


def _train_job(ds: GlanceDataset, model_cfg: HamConfig, tc: TrainConfig, out: Path) -> dict:
    """One model in a worker process (no per-step bar: several run at once)."""
    m = train(ds, model_cfg, tc, out, progress=False)
    m.pop("model_obj")
    return m


def _line(out: Path, m: dict) -> str:
    return (f"ham_train: {out.name}: accuracy {m['final']['accuracy']:.4f} after "
            f"{m['training']['steps']} steps ({m['train_seconds']:.1f} s, "
            f"{m['steps_per_second']:.1f} steps/s)")


def model_name(glances: int, random_policy: bool) -> str:
    return f"{'random' if random_policy else 'ham'}_g{glances:02d}.pt"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ham_train", description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", default=None, help="dataset file (default: shipped)")
    parser.add_argument("--config", default=None, help="ham.yaml (default: installed)")
    parser.add_argument("--glances", type=int, default=None)
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--random-policy", action="store_true", default=None)
    parser.add_argument("--gradient", choices=GRADIENT_MODES, default=None,
                        help="training.gradient: full | last_glance (default: ham.yaml)")
    parser.add_argument("--matmul", choices=tuple(MATMUL_DTYPES), default=None,
                        help="training.matmul: float32 | bfloat16 (default: ham.yaml)")
    parser.add_argument("--all", action="store_true",
                        help="train 1..10 glances with the learned and the random policy")
    parser.add_argument("--out", default=None,
                        help="checkpoint file (one model) or directory (--all); default: "
                             "the package's models/")
    parser.add_argument("--jobs", type=int, default=1,
                        help="models trained in parallel processes (one CPU thread each)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config)
        model_cfg = HamConfig.from_config(cfg)
        ds = load_dataset(args.dataset or default_dataset_path())
        jobs = ([(n, r) for r in (False, True) for n in range(1, 11)] if args.all
                else [(args.glances, args.random_policy)])
        tcs = [TrainConfig.from_config(cfg, glances=n, steps=args.steps, seed=args.seed,
                                       random_policy=r, gradient=args.gradient,
                                       matmul=args.matmul) for n, r in jobs]
    except (DatasetError, ValueError, OSError) as exc:
        print(f"ham_train: error: {exc}", file=sys.stderr)
        return 2
    out_dir = Path(args.out) if args.out and (args.all or Path(args.out).is_dir()) \
        else default_models_dir()

    def target(tc: TrainConfig) -> Path:
        if args.out and not args.all and not Path(args.out).is_dir():
            return Path(args.out)
        return out_dir / model_name(tc.glances, tc.random_policy)

    if args.jobs > 1 and len(tcs) > 1:
        import concurrent.futures as cf
        import multiprocessing as mp

        from tqdm import tqdm

        tcs.sort(key=lambda tc: -tc.glances)  # longest first: the pool stays busy
        with cf.ProcessPoolExecutor(args.jobs, mp_context=mp.get_context("spawn")) as pool:
            futs = {pool.submit(_train_job, ds, model_cfg, tc, target(tc)): tc for tc in tcs}
            with tqdm(total=len(futs), desc="models", unit="model") as bar:
                for fut in cf.as_completed(futs):
                    tc = futs[fut]
                    bar.write(_line(target(tc), fut.result()))
                    bar.update(1)
    else:
        for tc in tcs:
            m = train(ds, model_cfg, tc, target(tc), progress=not args.no_progress)
            print(_line(target(tc), m), flush=True)
    if args.all:
        from .evaluate import evaluate_dir, results_table

        table = results_table(evaluate_dir(out_dir, GlanceTable(ds)))
        (out_dir / "summary.md").write_text(table + "\n")
        print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
