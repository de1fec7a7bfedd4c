"""Resumable training: an interrupted run, resumed, ends bit-identical to an
uninterrupted one (weights and learning curve); resume files of other inputs or damaged ones
are refused naming the file; a real Ctrl-C (SIGINT) to `ham_train` and to `ham_train --all`
(worker processes) stops cleanly and the same command resumes, skipping finished models."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
import torch
import yaml
from ham_learning.checkpoint import load_checkpoint
from ham_learning.model import HamConfig
from ham_learning.paths import metrics_path
from ham_learning.resume import ResumeError, TrainingInterrupted, resume_path
from ham_learning.train_cli import main
from ham_learning.train_config import TrainConfig, load_config
from ham_learning.trainer import train
from haptic_dataset.dataset import load_dataset
from haptic_dataset.synthetic import make_synthetic

# tiny: 40 steps, evaluations every 10, batch 16 (the default bfloat16 matmuls)
TC = TrainConfig(glances=3, steps=40, batch_size=16, eval_every=10, eval_batches=2, seed=7)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    return make_synthetic(tmp_path_factory.mktemp("ds") / "syn.h5")


@pytest.fixture(scope="module")
def ds(data):
    return load_dataset(data)


@pytest.fixture(scope="module")
def reference(ds) -> dict:
    """The uninterrupted run."""
    return train(ds, HamConfig(), TC, None, progress=False)


def stop_after(n: int):
    """A `stop` that ends the run once `n` steps are done (it is asked before each step)."""
    calls = iter(range(10**9))
    return lambda: next(calls) >= n


def timeless(curve: list[dict]) -> list[dict]:
    return [{k: v for k, v in e.items() if k != "wall_s"} for e in curve]


def assert_same_run(a: dict, b: dict) -> None:
    sa, sb = a["model_obj"].state_dict(), b["model_obj"].state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k  # bit-identical, not close
    assert timeless(a["curve"]) == timeless(b["curve"])
    assert a["final"]["accuracy"] == b["final"]["accuracy"]


@pytest.mark.parametrize("at", [20, 25])  # at an evaluation, and between two
def test_interrupted_then_resumed_equals_uninterrupted(ds, reference, tmp_path, capsys,
                                                      at) -> None:
    out = tmp_path / "m.pt"
    with pytest.raises(TrainingInterrupted, match=f"interrupted at step {at}; rerun") as ei:
        train(ds, HamConfig(), TC, out, progress=False, stop=stop_after(at))
    assert ei.value.step == at and ei.value.resume == str(resume_path(out))
    assert resume_path(out).is_file() and not out.exists()
    blob = torch.load(resume_path(out), weights_only=True)  # no pickled objects
    assert blob["trainer"]["step"] == at and [e["step"] for e in blob["curve"]] == [10, 20]
    capsys.readouterr()
    resumed = train(ds, HamConfig(), TC, out, progress=False)
    assert f"resuming from step {at}" in capsys.readouterr().out
    assert_same_run(resumed, reference)
    assert not resume_path(out).exists()  # removed once the checkpoint is written
    _, meta = load_checkpoint(out)
    assert meta["step"] == TC.steps and meta["fingerprint"]["training"]["seed"] == TC.seed
    m = json.loads(metrics_path(out).read_text())
    assert timeless(m["curve"]) == timeless(reference["curve"])


def test_resume_file_of_other_inputs_is_refused(ds, tmp_path) -> None:
    out = tmp_path / "m.pt"
    with pytest.raises(TrainingInterrupted):
        train(ds, HamConfig(), TC, out, progress=False, stop=stop_after(10))
    other = replace(TC, lr=2e-3)
    with pytest.raises(ResumeError, match=r"m\.resume: resume file of a run with other "
                                          r"inputs \(training\.lr: 0\.001 in the file, 0\.002 "
                                          r"now\); rerun with --restart"):
        train(ds, HamConfig(), other, out, progress=False)
    with pytest.raises(ResumeError, match=r"model\.std: 0\.15 in the file, None now"):
        train(ds, HamConfig(std=None), TC, out, progress=False)
    assert resume_path(out).is_file()  # refused, not deleted
    # --restart's path: discard it and start over
    with pytest.raises(TrainingInterrupted, match="step 3;"):
        train(ds, HamConfig(), other, out, progress=False, restart=True, stop=stop_after(3))
    assert torch.load(resume_path(out), weights_only=True)["trainer"]["step"] == 3


def test_damaged_resume_file_is_an_error_naming_it(ds, data, tmp_path, capsys) -> None:
    out = tmp_path / "m.pt"
    with pytest.raises(TrainingInterrupted):
        train(ds, HamConfig(), TC, out, progress=False, stop=stop_after(10))
    good = resume_path(out).read_bytes()
    for bad, why in ((good[: len(good) // 2], "not a loadable resume file"),
                     (b"", "not a loadable resume file"),
                     (b"garbage" * 100, "not a loadable resume file")):
        resume_path(out).write_bytes(bad)
        with pytest.raises(ResumeError, match=f"{resume_path(out)}: {why}.*--restart"):
            train(ds, HamConfig(), TC, out, progress=False)
    torch.save({"format": "ham-train-resume", "version": 1}, resume_path(out))
    with pytest.raises(ResumeError, match="other inputs"):
        train(ds, HamConfig(), TC, out, progress=False)
    # the command line: exit 2 with the message, before any training
    resume_path(out).write_bytes(good[:100])
    assert main(["--dataset", str(data), "--out", str(out), "--glances", "3"]) == 2
    err = capsys.readouterr().err
    assert f"ham_train: error: {resume_path(out)}: not a loadable resume file" in err


def _config(tmp: Path, **training) -> Path:
    cfg = load_config()
    cfg["training"].update(training)
    path = tmp / "ham.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@contextlib.contextmanager
def _ham_train(*args: str) -> Iterator[subprocess.Popen]:
    """`ham_train args` in its own process group (as a shell job); killed, with any worker
    processes, when the test ends."""
    proc = subprocess.Popen([sys.executable, "-m", "ham_learning.train_cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            start_new_session=True)
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def _ctrl_c_when(proc: subprocess.Popen, ready, timeout: float = 180.0) -> tuple[str, str]:
    """Once `ready()`, SIGINT to the whole process group (what Ctrl-C in a terminal does);
    the output once it has exited."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no resume file appeared"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)
    return proc.communicate(timeout=120)


# big enough that a Ctrl-C sent once the first resume file is there lands before the end
# with the shipped placement augmentation (ham.yaml): its draws resume bit for bit too
SUB = replace(TC, glances=2, steps=100, eval_every=10, eval_batches=1, batch_size=8,
              jitter_x=0.1, jitter_yaw_deg=5.0)


# the parallel case: both workers must be mid-run at once, so each run outlasts the spread of
# the workers' start-ups (at 100 steps one worker once finished before the other had begun)
PAR = replace(SUB, steps=400)


@pytest.fixture(scope="module")
def sub_reference(ds) -> dict:
    return train(ds, HamConfig(), SUB, None, progress=False)


@pytest.fixture(scope="module")
def par_reference(ds) -> dict:
    return train(ds, HamConfig(), PAR, None, progress=False)


def assert_checkpoint_is(out: Path, ref: dict) -> None:
    """`out`'s weights and curve are `ref`'s (float16 on disk: the reference's rounding)."""
    model, _ = load_checkpoint(out)
    for k, v in model.state_dict().items():
        assert torch.equal(v, ref["model_obj"].state_dict()[k].half().float()), k
    m = json.loads(metrics_path(out).read_text())
    assert timeless(m["curve"]) == json.loads(json.dumps(timeless(ref["curve"])))


def _sub_cmd(data: Path, tmp: Path, out: Path, *glances: int, jobs: int = 1,
             steps: int = SUB.steps) -> list[str]:
    cfg = _config(tmp, batch_size=SUB.batch_size, eval_every=SUB.eval_every,
                  eval_batches=SUB.eval_batches, seed=SUB.seed, jitter_x=SUB.jitter_x,
                  jitter_yaw_deg=SUB.jitter_yaw_deg)
    return ["--dataset", str(data), "--config", str(cfg), "--out", str(out), "--steps",
            str(steps), "--jobs", str(jobs), "--no-progress", "--glances",
            *map(str, glances)]


def test_sigint_to_ham_train_then_the_same_command_resumes(data, sub_reference, tmp_path,
                                                           capsys) -> None:
    out = tmp_path / "m.pt"
    cmd = _sub_cmd(data, tmp_path, out, SUB.glances)
    with _ham_train(*cmd) as proc:
        stdout, stderr = _ctrl_c_when(proc, resume_path(out).exists)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr, stderr
    step = torch.load(resume_path(out), weights_only=True)["trainer"]["step"]
    assert SUB.eval_every <= step < SUB.steps and not out.exists()
    assert f"m.pt: interrupted at step {step}; rerun the same command to resume" in stderr
    capsys.readouterr()
    assert main(cmd) == 0  # the same command (in this process: no second start-up)
    assert f"resuming from step {step}" in capsys.readouterr().out
    assert not resume_path(out).exists()
    assert_checkpoint_is(out, sub_reference)
    # the same command once more: nothing to do
    capsys.readouterr()
    assert main(cmd) == 0
    assert "m.pt: already trained with these inputs" in capsys.readouterr().out


def test_sigint_to_parallel_ham_train_resumes_each_model_and_skips_finished(
        data, par_reference, tmp_path, capfd) -> None:
    models = tmp_path / "models"
    assert main(_sub_cmd(data, tmp_path, models / "ham_g01.pt", 1, steps=PAR.steps)) == 0
    cmd = _sub_cmd(data, tmp_path, models, 1, 2, 3, jobs=2, steps=PAR.steps)
    running = [models / "ham_g02.pt", models / "ham_g03.pt"]
    with _ham_train(*cmd) as proc:
        stdout, stderr = _ctrl_c_when(proc, lambda: all(resume_path(p).exists()
                                                        for p in running))
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr, stderr
    assert "ham_g01.pt: already trained with these inputs" in stdout
    assert "ham_train: interrupted; rerun the same command to resume" in stderr
    steps = {}
    for p in running:
        steps[p] = torch.load(resume_path(p), weights_only=True)["trainer"]["step"]
        assert f"{p.name}: interrupted at step {steps[p]}" in stderr and not p.exists()
    # the same command, but one model after the other in this process (the workers run the
    # same train(); two more worker start-ups would double the test's time)
    capfd.readouterr()
    assert main(_sub_cmd(data, tmp_path, models, 1, 2, 3, jobs=1, steps=PAR.steps)) == 0
    stdout = capfd.readouterr().out
    assert "ham_g01.pt: already trained with these inputs" in stdout
    for p in running:
        assert f"{p.name}: resuming from step {steps[p]}" in stdout
        assert load_checkpoint(p)[1]["step"] == PAR.steps and not resume_path(p).exists()
    assert_checkpoint_is(models / "ham_g02.pt", par_reference)  # PAR is the 2-glance model
