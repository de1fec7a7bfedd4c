"""ham_train --ray over the two-node loopback cluster: one Ray task per model, the checkpoints
and metrics written on this machine where a local run writes them, the same weights and
accuracies as a local run, found finished by a local rerun; a Ctrl-C keeps each running
model's state as a local resume file and cancels the waiting ones; a task whose node is lost
runs again to the same weights; a wrong address and --jobs are clear errors."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
import torch
import yaml
from ham_learning.checkpoint import load_checkpoint
from ham_learning.model import HamConfig
from ham_learning.paths import metrics_path
from ham_learning.resume import TrainingInterrupted, resume_path
from ham_learning.train_cli import main
from ham_learning.train_config import TrainConfig, load_config
from ham_learning.trainer import train
from haptic_bringup.processes import resolve_executable
from haptic_dataset.dataset import load_dataset
from haptic_dataset.synthetic import make_synthetic

MODELS = ("ham_g01.pt", "ham_g02.pt")


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> tuple[Path, Path]:
    """The synthetic dataset and a tiny ham.yaml (evaluations every 10 steps on one batch
    of 8; the shipped placement augmentation kept: its draws must match too)."""
    d = tmp_path_factory.mktemp("train_ray")
    cfg = load_config()
    cfg["training"].update(batch_size=8, eval_every=10, eval_batches=1, seed=3)
    (d / "ham.yaml").write_text(yaml.safe_dump(cfg))
    return make_synthetic(d / "syn.h5"), d / "ham.yaml"


def _args(data: tuple[Path, Path], out: Path, steps: int = 30,
          glances: tuple[int, ...] = (1, 2)) -> list[str]:
    return ["--dataset", str(data[0]), "--config", str(data[1]), "--out", str(out),
            "--steps", str(steps), "--no-progress", "--glances", *map(str, glances)]


def _ham_train(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    cmd = [str(resolve_executable("ham_learning", "ham_train")), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def timeless(curve: list[dict]) -> list[dict]:
    return [{k: v for k, v in e.items() if k != "wall_s"} for e in curve]


def test_ray_training_is_the_local_training(ray_cluster, data, tmp_path: Path,
                                            capsys) -> None:
    on_ray, local = tmp_path / "ray", tmp_path / "local"
    t0 = time.monotonic()
    r = _ham_train(*_args(data, on_ray), "--ray", ray_cluster.address)
    t_ray = time.monotonic() - t0
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"2 model(s) as Ray tasks on the cluster at {ray_cluster.address}" in r.stdout
    t0 = time.monotonic()
    assert main(_args(data, local)) == 0  # the local run, in this process (no ray.init)
    t_local = time.monotonic() - t0
    for name in MODELS:
        assert f"ham_train: {name}: accuracy " in r.stdout, r.stdout
        assert not resume_path(on_ray / name).exists()
        a, meta_a = load_checkpoint(on_ray / name)
        b, meta_b = load_checkpoint(local / name)
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys()
        for k in sa:
            assert torch.equal(sa[k], sb[k]), (name, k)
        ma = json.loads(metrics_path(on_ray / name).read_text())
        mb = json.loads(metrics_path(local / name).read_text())
        assert ma["final"]["accuracy"] == mb["final"]["accuracy"] == meta_a["accuracy"]
        assert timeless(ma["curve"]) == timeless(mb["curve"])
        assert ma["fingerprint"] == mb["fingerprint"] == meta_a["fingerprint"]
        assert meta_a["step"] == meta_b["step"] == 30
    assert not list(on_ray.glob(".*.tmp"))
    # the local command over the directory Ray filled: nothing left to do (in this process:
    # no ray.init, nothing trained)
    capsys.readouterr()
    assert main(_args(data, on_ray)) == 0
    out = capsys.readouterr().out
    for name in MODELS:
        assert f"ham_train: {name}: already trained with these inputs" in out, out
    with capsys.disabled():
        print(f"\nham_train --ray {t_ray:.1f} s (a process), local {t_local:.1f} s (in this "
              "one)")


def _worker_resumes(since: float, where: str = "ham_train_ray_*") -> list[Path]:
    """The resume files the tasks write in their temporary directories `where` (the workers
    run on this machine: a task is past its first evaluation once its file exists)."""
    found = []
    for p in Path(tempfile.gettempdir()).glob(f"{where}/*.resume"):
        with contextlib.suppress(OSError):  # (gone meanwhile)
            if p.stat().st_mtime >= since:
                found.append(p)
    return found


def test_ctrl_c_keeps_each_running_model_as_a_local_resume_file(ray_cluster, data,
                                                                tmp_path: Path,
                                                                capsys) -> None:
    """Three models on the cluster's two CPUs: two run (the longest first), the third waits
    (a task never lends its CPU to another); Ctrl-C: each running one comes back as its
    resume file, the waiting one is cancelled."""
    out = tmp_path / "models"
    steps = 2000  # far more than the test waits for: both tasks are mid-run at the Ctrl-C
    cmd = [str(resolve_executable("ham_learning", "ham_train")),
           *_args(data, out, steps, glances=(1, 2, 3)), "--ray", ray_cluster.address]
    since = time.time() - 1
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while len(_worker_resumes(since)) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the tasks wrote no resume files"
            time.sleep(0.1)
        time.sleep(0.5)  # (a third task, had it started, would be past its start-up now)
        assert sorted(p.name for p in _worker_resumes(since)) == ["ham_g02.resume",
                                                                   "ham_g03.resume"]
        os.kill(proc.pid, signal.SIGINT)  # the driver only: the workers are not its children
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr, stderr
    assert "ham_train: not started: ham_g01.pt" in stderr, stderr
    assert "ham_train: interrupted; rerun the same command to resume" in stderr
    assert not resume_path(out / "ham_g01.pt").exists()
    assert not _worker_resumes(since)  # the tasks' temporary directories are gone
    # a local run takes each file the cluster's tasks returned (it resumes, stopped at once)
    cfg = load_config(data[1])
    ds = load_dataset(data[0])
    for glances in (2, 3):
        name = f"ham_g{glances:02d}.pt"
        step = torch.load(resume_path(out / name), weights_only=True)["trainer"]["step"]
        assert 10 <= step < steps and not (out / name).exists()
        assert f"ham_train: {name}: interrupted at step {step}; rerun" in stderr, stderr
        tc = TrainConfig.from_config(cfg, glances=glances, steps=steps)
        with pytest.raises(TrainingInterrupted) as ei:
            train(ds, HamConfig.from_config(cfg), tc, out / name, progress=False,
                  stop=lambda: True)
        assert ei.value.step == step
        assert f"{name}: resuming from step {step}" in capsys.readouterr().out


def test_a_wrong_address_is_a_clear_error(data, tmp_path: Path) -> None:
    # a process of its own: this one may be joined to the test cluster already (connect
    # would keep that connection)
    r = _ham_train(*_args(data, tmp_path / "m"), "--ray", "127.0.0.1:9")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "ham_train: error: no Ray cluster at '127.0.0.1:9'" in r.stderr, r.stderr
    assert not (tmp_path / "m").exists()


def test_jobs_with_ray_is_refused(data, tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as ei:
        main([*_args(data, tmp_path / "m"), "--ray", "auto", "--jobs", "2"])
    assert ei.value.code == 2
    assert "--jobs does not apply with --ray" in capsys.readouterr().err


def test_a_task_whose_node_is_lost_runs_again_to_the_same_weights(ray_cluster, data,
                                                                  tmp_path: Path) -> None:
    """Three models on three one-CPU nodes (one task each); the third node removed while its
    task trains: that task runs again elsewhere, from the same inputs, to the weights an
    uninterrupted run gets (computed here, in this process)."""
    steps, glances = 150, (1, 2, 3)
    extra = ray_cluster.add_worker()
    on_extra = f"ham_train_ray_{extra.node_id[:12]}_*"  # train_task's directory there
    out = tmp_path / "models"
    cmd = [str(resolve_executable("ham_learning", "ham_train")),
           *_args(data, out, steps, glances), "--ray", ray_cluster.address]
    since = time.time() - 1
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        while not _worker_resumes(since, on_extra):  # its task is past its first evaluation
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no task wrote a resume file on the new node"
            time.sleep(0.05)
        ray_cluster.remove(extra)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        left = _worker_resumes(since)
        for p in left:
            shutil.rmtree(p.parent, ignore_errors=True)
    assert proc.returncode == 0, stdout + stderr
    for n in glances:
        assert f"ham_train: ham_g{n:02d}.pt: accuracy " in stdout, stdout
    # the lost task's directory, never cleaned up (its process was killed): it really died
    assert [p.parent.match(on_extra) for p in left] == [True], left
    lost = left[0].with_suffix(".pt").name
    cfg = load_config(data[1])
    ref = train(load_dataset(data[0]), HamConfig.from_config(cfg),
                TrainConfig.from_config(cfg, glances=int(lost[5:7]), steps=steps), None,
                progress=False)
    model, meta = load_checkpoint(out / lost)
    for k, v in model.state_dict().items():  # float16 on disk: the reference's rounding
        assert torch.equal(v, ref["model_obj"].state_dict()[k].half().float()), (lost, k)
    assert meta["accuracy"] == ref["final"]["accuracy"]
