"""`ham_train`: train HAMs on the cached dataset, one or many, locally, in processes or on Ray.

    ham_train --glances 4                    # one model -> models/ham_g4.pt (+ .metrics.json)
    ham_train --all                          # 1..10 glances, learned and random-pose policies
    ham_train --glances 4 --random-policy    # the random-pose baseline of the same architecture
    ham_train --glances 2 4 --jobs 2         # several models, in parallel processes
    ham_train --all --ray auto               # one Ray task per model on this machine's
                                             # cluster (or --ray HEAD:PORT): train_ray.py
    ham_train --glances 3 --noise 0.02,4,0.1 --out DIR  # through tactile defects (augment.py)
    ham_train --glances 1 --jitter-x 0.1 --jitter-yaw 5 --out DIR  # for placements off by
                                             # +-1 cm along x and +-5 deg (augment.py)

The training itself is trainer.py; interrupted runs resume (EPILOG, `ham_train --help`).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from haptic_dataset.dataset import DatasetError, GlanceDataset, load_dataset
from haptic_dataset.lookup import GlanceTable
from haptic_dataset.paths import default_dataset_path

from .arithmetic import SETTINGS as MATMUL_SETTINGS
from .arithmetic import resolve_matmul
from .model import GRADIENT_MODES, HamConfig
from .paths import default_models_dir, model_name
from .resume import (
    ResumeError,
    TrainingInterrupted,
    dataset_digest,
    fingerprint,
    load_resume,
    resume_path,
)
from .train_config import TrainConfig, load_config
from .trainer import finished_metrics, sigint_flag, summary_line, train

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
                             "noise; ham_learning.augment), drawn afresh per glance")
    parser.add_argument("--jitter-x", type=float, default=None, metavar="X_UNITS",
                        help="train for objects placed off-centre along the zone's x axis "
                             "(x units: 0.1 = 1 cm), one offset per episode")
    parser.add_argument("--jitter-yaw", type=float, default=None, metavar="DEG",
                        help="train for objects turned by up to this yaw (deg), one per "
                             "episode (ham_learning.augment.yaw_images)")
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
                print(summary_line(target(tc), m), flush=True)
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
                bar.write(summary_line(target(futs[fut]), m))
                bar.update(1)
    if waiting:
        stopped.append(f"ham_train: not started: {', '.join(sorted(waiting))}")
    if error is not None:
        raise error


if __name__ == "__main__":
    sys.exit(main())
