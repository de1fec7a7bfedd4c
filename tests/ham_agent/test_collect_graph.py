"""End to end through the graph: collect_dataset records a 3 x 3 x 2 sweep (sim + controllers +
glance controller + collector as processes), is SIGKILLed and SIGINTed mid-way, and resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
from haptic_bringup.processes import resolve_executable
from haptic_dataset.dataset import DatasetSpec, load_dataset

CONFIG = """\
dataset:
  zone: zone_1
  objects: [cuboid, house]
  x: {min: -0.4, max: 0.4, count: 3}
  phi_over_pi: {min: -0.1, max: 0.1, count: 3}
"""


def _start(cfg: Path, out: Path) -> subprocess.Popen:
    cmd = [str(resolve_executable("haptic_bringup", "collect_dataset")), "--out", str(out),
           "--config", str(cfg), "--workers", "1"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def _wait_parts(parts: Path, n: int, proc: subprocess.Popen, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        have = len(list(parts.glob("o*_x*.npz")))
        if have >= n:
            return have
        assert proc.poll() is None, proc.stdout.read()
        time.sleep(0.1)
    raise AssertionError(f"fewer than {n} rows after {timeout} s")


def _no_orphans(parts: Path) -> None:
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        ps = subprocess.run(["pgrep", "-f", "--", f"--parts {parts}"], capture_output=True,
                            text=True)
        assert ps.returncode in (0, 1), ps.stderr  # 1: no match
        if ps.returncode == 1:
            return
        time.sleep(0.2)
    raise AssertionError(f"collector processes survived their driver: {ps.stdout}")


def test_sweep_through_the_graph_survives_kill_and_interrupt(tmp_path: Path) -> None:
    cfg, out = tmp_path / "small.yaml", tmp_path / "small.h5"
    cfg.write_text(CONFIG)
    parts = tmp_path / "small.h5.parts"
    spec = DatasetSpec.load(cfg)

    first = _start(cfg, out)
    _wait_parts(parts, 1, first, 120)
    os.killpg(first.pid, signal.SIGKILL)  # the driver and everything in its session
    first.wait(10)
    _no_orphans(parts)
    done = len(list(parts.glob("o*_x*.npz")))
    assert 1 <= done < 6 and not list(parts.glob(".*.tmp"))

    second = _start(cfg, out)
    _wait_parts(parts, done + 1, second, 120)
    second.send_signal(signal.SIGINT)
    text = second.communicate(timeout=30)[0]
    assert second.returncode == 130 and "rerun the same command to resume" in text, text
    _no_orphans(parts)
    done2 = len(list(parts.glob("o*_x*.npz")))
    assert done2 > done and not out.exists()
    mtimes = {p.name: p.stat().st_mtime_ns for p in parts.glob("o*_x*.npz")}

    third = _start(cfg, out)
    text = third.communicate(timeout=300)[0]
    assert third.returncode == 0, text
    assert f"{done2}/6 rows on disk" in text
    # rows recorded before were kept, not redone
    assert all(p.stat().st_mtime_ns == mtimes[p.name] for p in parts.glob("o*_x*.npz")
               if p.name in mtimes)

    ds = load_dataset(out, expect=spec)
    assert ds.size == 18 and ds.metadata["entries"] == 18
    assert ds.metadata["recorded_through"].startswith("execute_glance")
    assert ds.metadata["simulator"]["lockstep"] is True
    assert sum(ds.outcome_counts().values()) == 18
    # the cuboid top is flat and 10 cm wide: the level pad (phi = 0) touches it at every x
    # (tilted, the rim of the housing may meet it first: HIGH_FORCE, stored as such)
    level = ds.outcome[0, :, 1]
    assert (level == 0).all(), ds.outcome_counts()
    assert (ds.pressure[0, :, 1].max(axis=(-1, -2)) >= 0.25).all()
    assert (ds.pressure[ds.outcome != 0] == 0).all()
    # each entry is its own glance: distinct poses, sim time moving forward within a row
    # (failed ones too: the pose and wrench of the stop). The whole pose, orientation too: the
    # pad turns about its centre, so the +phi and -phi glances at one x may stop with the
    # centre at the same place to 0.1 mm (a fresh-clone CI run met exactly that)
    poses = ds.sensor_pose[0].reshape(-1, 7)
    assert len({tuple(np.round(p, 4)) for p in poses}) == 9
    assert (np.abs(poses[:, 2] - 0.8) < 0.03).all()  # the pad at the cuboid's top (5 cm)
    assert (np.linalg.norm(ds.wrench[0].reshape(-1, 6)[:, :3], axis=1) > 0).all()
    assert (np.diff(ds.sim_time[0], axis=-1) > 0).all()
    # a rerun with everything on disk only reassembles
    again = _start(cfg, out)
    text = again.communicate(timeout=120)[0]
    assert again.returncode == 0 and "6/6 rows on disk" in text and "this run 0 glances" in text
