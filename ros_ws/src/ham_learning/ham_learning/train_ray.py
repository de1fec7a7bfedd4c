"""`ham_train --ray ADDRESS`: the models still to train as Ray tasks, one per model, their files
written on this machine where a local run writes them.

    ham_train --all --ray auto                    # `make models`' 20 models over this
                                                  # machine's cluster (`ray start`), into
                                                  # models/ (`make models RAY=auto`)
    ham_train --glances 2 4 --ray HEAD:6379 --out DIR

Each model is one task of `training.threads` CPUs. It gets the dataset (put in the object
store once: the workers need none of this machine's files), the model and training config,
and the bytes of the model's resume file where this machine has one; it runs `train()` into a
temporary directory on its worker and returns the checkpoint's and the metrics file's bytes
(stopped: the resume file's). This machine writes them atomically at the paths a local run
writes, so the directory is a local run's: a later local `ham_train` finds each model
finished (same fingerprint) or resumes it. Nothing is left on the workers but the
temporary directory (ham_train_ray_<node id>_*) of a task whose process was killed.

`training.matmul: auto` is resolved by each worker process on its own CPU
(ham_learning.arithmetic), as each local process resolves it. A task whose worker or node dies
is run again (TASK_RETRIES) from the same inputs (seed, resume state): on a CPU of the same
kind it gives the same weights.

Ctrl-C: the running tasks are told to stop (a stop actor they poll every STOP_POLL_S); each
stops between two steps and returns its resume state, written here as a local run's .resume
file (the same command, with or without --ray, resumes it); the tasks not yet started are
cancelled. A second Ctrl-C (or a task that does not answer in STOP_WAIT_S) cancels what is
left at once: those models keep the resume file they started from, if any.
"""

from __future__ import annotations

import contextlib
import json
import queue
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from haptic_common.ray_cluster import ClusterError, connect
from haptic_dataset.dataset import GlanceDataset

from .checkpoint import atomic_write_bytes
from .model import HamConfig
from .paths import metrics_path
from .resume import (
    TrainingInterrupted,
    comparable,
    dataset_digest,
    differences,
    fingerprint,
    load_resume,
    resume_path,
)
from .train_config import TrainConfig
from .trainer import sigint_flag, summary_line, train

TASK_RETRIES = 3  # runs again of a task whose worker process or node died (not its errors)
POLL_S = 0.2  # s between looks at the tasks in flight
STOP_POLL_S = 0.5  # s between a running task's looks at the stop actor
BEGIN_WAIT_S = 60.0  # s a starting task waits for the stop actor (then trains without it)
STOP_WAIT_S = 60.0  # s the running tasks get, after a Ctrl-C, to return their resume state


class StopFlag:
    """The driver's stop request, as a small actor. `begin` (a task starting) and `stop` (the
    driver's Ctrl-C) run one at a time: `stop` names every task that has begun (each will
    stop and return its state), a task that begins after it learns that it must not."""

    def __init__(self) -> None:
        self._stop = False
        self._started: set[str] = set()

    def begin(self, key: str) -> bool:
        """A task starts: True if it must not (the driver has stopped)."""
        if not self._stop:
            self._started.add(key)
        return self._stop

    def stop(self) -> list[str]:
        """Stop every task; the keys of those that had begun."""
        self._stop = True
        return sorted(self._started)

    def stopped(self) -> bool:
        return self._stop


def _watch(flag: Any, key: str, begun: queue.SimpleQueue, stop: threading.Event,
           done: threading.Event) -> None:
    """A task's thread that asks the stop actor: once whether the task may begin (the answer
    put in `begun`), then every STOP_POLL_S whether to stop (sets `stop`) until `done`.

    Not the task's own thread: Ray lends the CPUs of a task blocked in `ray.get` there to
    other tasks (its deadlock avoidance), and more models would train at once than the
    cluster has CPUs for."""
    import ray

    must_not = False
    try:
        must_not = bool(ray.get(flag.begin.remote(key), timeout=BEGIN_WAIT_S))
    except ray.exceptions.RayError:  # no stop actor: train without one
        return
    finally:
        begun.put(must_not)
    while not done.wait(STOP_POLL_S):
        try:
            if ray.get(flag.stopped.remote(), timeout=30.0):
                stop.set()
                return
        except ray.exceptions.RayError:  # the driver (and its actor) gone: the job ends too
            return


def train_task(ds: GlanceDataset, model_cfg: HamConfig, tc: TrainConfig, key: str, name: str,
               resume: bytes | None, flag: Any) -> dict[str, Any]:
    """One model on a Ray worker: `train()` into a temporary directory, the files' bytes
    returned (`checkpoint`, `metrics`), or on a stop `interrupted` (the step) and `resume`
    (the resume file's bytes, None before the first step), or `not_started`."""
    import ray

    begun: queue.SimpleQueue = queue.SimpleQueue()
    stop, done = threading.Event(), threading.Event()
    threading.Thread(target=_watch, args=(flag, key, begun, stop, done), daemon=True).start()
    try:
        if begun.get():
            return {"not_started": True}
        node = ray.util.get_node_ip_address()
        node_id = ray.get_runtime_context().get_node_id()  # in the name: whose a stray one is
        with tempfile.TemporaryDirectory(prefix=f"ham_train_ray_{node_id[:12]}_") as tmp:
            out = Path(tmp) / name
            if resume is not None:
                resume_path(out).write_bytes(resume)
            try:
                train(ds, model_cfg, tc, out, progress=False, stop=stop.is_set)
            except TrainingInterrupted as exc:
                blob = resume_path(out).read_bytes() if exc.resume else resume
                return {"interrupted": exc.step, "resume": blob, "node": node}
            return {"checkpoint": out.read_bytes(), "metrics": metrics_path(out).read_text(),
                    "node": node}
    finally:
        done.set()


def _cause(exc: BaseException) -> str:
    """The last line of the error a Ray call hides behind its own wrapper."""
    cause = getattr(exc, "cause", None) or exc
    lines = [ln for ln in str(cause).strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else type(cause).__name__


def _check_room(threads: int) -> tuple[float, int]:
    """(CPUs, nodes) of the cluster; ClusterError if no node has `threads` CPUs."""
    import ray

    nodes = [n for n in ray.nodes() if n.get("Alive")]
    cpus = [float(n.get("Resources", {}).get("CPU", 0.0)) for n in nodes]
    if max(cpus, default=0.0) < threads:
        raise ClusterError(f"no node of the cluster has {threads} CPU(s) for a model "
                           f"(training.threads; the biggest has {max(cpus, default=0.0):g}): "
                           "lower training.threads or add a bigger node")
    return sum(cpus), len(nodes)


def train_on_ray(address: str, ds: GlanceDataset, model_cfg: HamConfig,
                 tcs: Sequence[TrainConfig], target: Callable[[TrainConfig], Path],
                 restart: bool, progress: bool, stopped: list[str], errors: list[str]) -> None:
    """Train `tcs` as Ray tasks on the cluster at `address`; each finished model's files are
    written at `target(tc)` as it comes back, its `summary_line` printed. Lines of interrupted and
    not started models go to `stopped`, of failed ones to `errors`; ClusterError if the
    cluster cannot be joined or has no node big enough."""
    import ray

    joined = ray.is_initialized()
    connect(address)
    try:
        _run(address, ds, model_cfg, tcs, target, restart, progress, stopped, errors)
    finally:
        if not joined:
            ray.shutdown()


def _run(address: str, ds: GlanceDataset, model_cfg: HamConfig, tcs: Sequence[TrainConfig],
         target: Callable[[TrainConfig], Path], restart: bool, progress: bool,
         stopped: list[str], errors: list[str]) -> None:
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy
    from tqdm import tqdm

    cpus, nodes = _check_room(max(tc.threads for tc in tcs))
    here = ray.get_runtime_context().get_node_id()
    flag = ray.remote(num_cpus=0, max_restarts=0)(StopFlag).options(
        scheduling_strategy=NodeAffinitySchedulingStrategy(here, soft=True)).remote()
    digest = dataset_digest(ds)
    ds_ref = ray.put(ds)
    task = ray.remote(train_task)
    pending: dict[Any, tuple[str, TrainConfig]] = {}
    for i, tc in enumerate(sorted(tcs, key=lambda tc: -tc.glances)):  # longest first
        out = target(tc)
        resume = None
        if restart:
            resume_path(out).unlink(missing_ok=True)
        elif resume_path(out).exists():
            step = load_resume(resume_path(out), fingerprint(digest, model_cfg, tc))[
                "trainer"]["step"]
            resume = resume_path(out).read_bytes()
            print(f"ham_train: {out.name}: resuming from step {step} ({resume_path(out)}) on "
                  "the cluster", flush=True)
        ref = task.options(num_cpus=tc.threads, max_retries=TASK_RETRIES,
                           retry_exceptions=False).remote(ds_ref, model_cfg, tc, str(i),
                                                          out.name, resume, flag)
        pending[ref] = (str(i), tc)
    print(f"ham_train: {len(pending)} model(s) as Ray tasks on the cluster at {address} "
          f"({nodes} node(s), {cpus:g} CPUs)", flush=True)
    waiting: list[str] = []
    bar = tqdm(total=len(pending), desc="models", unit="model", disable=not progress,
               dynamic_ncols=True)
    deadline: float | None = None
    try:
        with sigint_flag() as interrupted, contextlib.closing(bar):
            while pending:
                if interrupted() and deadline is None:
                    started = set(ray.get(flag.stop.remote(), timeout=30.0))
                    for ref, (key, _tc) in pending.items():
                        if key not in started:
                            ray.cancel(ref)  # told at `begin` not to start, if it gets there
                    deadline = time.monotonic() + STOP_WAIT_S
                if deadline is not None and time.monotonic() > deadline:
                    raise KeyboardInterrupt
                done, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
                for ref in done:
                    _key, tc = pending.pop(ref)
                    _take(ref, tc, target(tc), fingerprint(digest, model_cfg, tc), bar,
                          stopped, errors, waiting)
    except (KeyboardInterrupt, ray.exceptions.GetTimeoutError):
        for ref, (_key, tc) in pending.items():
            ray.cancel(ref, force=True)
            stopped.append(f"ham_train: {target(tc).name}: cancelled on the cluster "
                           f"(kept: the resume file it started from, if any)")
    finally:
        ray.kill(flag)
    if waiting:
        stopped.append(f"ham_train: not started: {', '.join(sorted(waiting))}")


def _take(ref: Any, tc: TrainConfig, out: Path, fp: dict[str, Any], bar: Any,
          stopped: list[str], errors: list[str], waiting: list[str]) -> None:
    """A task's result: its files written at `out` (a finished model) or its resume file
    (an interrupted one)."""
    import ray

    try:
        res = ray.get(ref)
    except ray.exceptions.TaskCancelledError:
        waiting.append(out.name)
        return
    except ray.exceptions.RayError as exc:
        errors.append(f"ham_train: error: {out.name}: failed on the cluster: {_cause(exc)} "
                      "(every node needs the workspace: `tools/ros_env.sh ray start ...`)")
        return
    if res.get("not_started"):
        waiting.append(out.name)
        return
    if "interrupted" in res:
        if res["resume"] is not None:
            atomic_write_bytes(resume_path(out), res["resume"])
        stopped.append(f"ham_train: {out.name}: {TrainingInterrupted(res['interrupted'], None)}"
                       f" (on {res['node']})")
        return
    m = json.loads(res["metrics"])
    want = json.loads(json.dumps(fp))
    got = comparable(m.get("fingerprint"))
    if got != want:  # e.g. another torch version on that node: a local run would retrain it
        errors.append(f"ham_train: error: {out.name}: trained on {res['node']} with other "
                      f"inputs than here ({'; '.join(differences(got, want))}); not written")
        return
    atomic_write_bytes(metrics_path(out), res["metrics"].encode())  # as train() writes them
    atomic_write_bytes(out, res["checkpoint"])
    resume_path(out).unlink(missing_ok=True)
    bar.write(f"{summary_line(out, m)} on {res['node']}")
    bar.update(1)
