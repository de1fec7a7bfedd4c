"""collect_dataset over a two-node Ray cluster on this machine: the same part files and the
same glances as a local run with as many workers; a node lost mid-recording loses and
duplicates no row; every Ray socket stays on 127.0.0.1.

"The same glances", not the same bytes: two local runs of the lockstep graph already differ
(measured on this grid: identical outcomes and contact patterns, peak forces up to 2.8 N and
glance end times up to 0.36 s sim apart; after a resume a row starts from a fresh arm and a
borderline glance can change its outcome; docs/cluster.md), so runs are compared as closely
as two runs of the graph agree."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from haptic_bringup.processes import resolve_executable
from haptic_dataset.dataset import DatasetSpec, load_dataset
from ray_sockets import ray_sockets, ray_sockets_off_loopback

CONFIG = """\
dataset:
  zone: zone_1
  objects: [cuboid, house]
  x: {min: -0.4, max: 0.4, count: 3}
  phi_over_pi: {min: -0.1, max: 0.1, count: 3}
"""


def assert_same_glances(a, b) -> None:
    """Agreeing as two runs of the graph agree: outcomes on at least 90 % of the glances (a
    borderline glance, a rim just touched, may flip when the arm comes from elsewhere, as
    after a resume), and where the outcomes agree the contact patterns (taxels over 0.05) on
    99 % of the taxels, the pad position within 5 mm and the peak force within 1 N at the
    median (run to run: up to 2.8 N on one glance)."""
    same = a.outcome == b.outcome
    assert same.mean() >= 0.9, (a.outcome, b.outcome)
    contact = (a.pressure > 0.05) == (b.pressure > 0.05)
    assert contact[same].mean() >= 0.99, contact[same].mean()
    np.testing.assert_allclose(a.sensor_pose[..., :3][same], b.sensor_pose[..., :3][same],
                               atol=0.005)
    assert np.median(np.abs(a.peak_force - b.peak_force)[same]) <= 1.0


def _collect(cfg: Path, out: Path, *extra: str, timeout: float = 240) -> str:
    cmd = [str(resolve_executable("haptic_bringup", "collect_dataset")), "--out", str(out),
           "--config", str(cfg), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    return text


def _first_row(proc: subprocess.Popen, parts: Path, timeout: float = 180) -> None:
    """Until the running `proc` has written its first part file."""
    deadline = time.monotonic() + timeout
    while not list(parts.glob("o*_x*.npz")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read()
        time.sleep(0.1)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("local")
    cfg = d / "small.yaml"
    cfg.write_text(CONFIG)
    _collect(cfg, d / "small.h5", "--workers", "2")
    return cfg, d / "small.h5"


def test_a_ray_recording_is_the_local_recording(ray_cluster, local_run, tmp_path: Path) -> None:
    """Stopped with SIGTERM after its first row, then resumed: the rows of both runs make the
    local recording."""
    cfg, local = local_run
    out, parts = tmp_path / "small.h5", tmp_path / "small.h5.parts"
    cmd = [str(resolve_executable("haptic_bringup", "collect_dataset")), "--out", str(out),
           "--config", str(cfg), "--ray", ray_cluster.address, "--workers", "2"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _first_row(first, parts)
        first.send_signal(signal.SIGTERM)
        text = first.communicate(timeout=60)[0]
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 130 and "rerun to resume" in text, text
    done = len(list(parts.glob("o*_x*.npz")))
    assert 1 <= done < 6 and not out.exists()
    text = _collect(cfg, out, "--ray", ray_cluster.address, "--workers", "2")
    assert f"{done}/6 rows on disk" in text and "2 robot stack(s) on the Ray cluster" in text
    # GCS, raylets, workers: found, so the next check bites (the driver's: the next test)
    assert len(ray_sockets(ray_cluster.session)) >= 4
    assert ray_sockets_off_loopback(ray_cluster.session) == []
    a, b = load_dataset(local, expect=DatasetSpec.load(cfg)), load_dataset(out)
    assert a.size == b.size == 18
    assert_same_glances(a, b)
    assert (a.outcome == 0).sum() >= 6  # real contacts, not an all-failed grid
    for key in ("git_commit", "source_sha256", "mujoco", "simulator"):  # the same provenance
        assert a.metadata[key] == b.metadata[key], key
    parts = sorted(p.name for p in (out.parent / "small.h5.parts").glob("o*_x*.npz"))
    assert parts == sorted(p.name for p in (local.parent / "small.h5.parts").glob("o*_x*.npz"))


def test_a_node_lost_mid_recording_loses_and_duplicates_nothing(ray_cluster, local_run,
                                                                tmp_path: Path) -> None:
    cfg, local = local_run
    extra = ray_cluster.add_worker()  # a third node: one stack on each of the three
    out, parts = tmp_path / "small.h5", tmp_path / "small.h5.parts"
    cmd = [str(resolve_executable("haptic_bringup", "collect_dataset")), "--out", str(out),
           "--config", str(cfg), "--ray", ray_cluster.address, "--workers", "3"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _first_row(proc, parts)  # every stack is mid-row now
        # the driver too (a Ray process of its own), while it runs
        assert ray_sockets_off_loopback(ray_cluster.session, (proc.pid,)) == []
        ray_cluster.remove(extra)
        text = proc.communicate(timeout=240)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, text
    assert "lost" in text and "go to the 2 stack(s) left" in text, text
    names = [p.name for p in parts.glob("o*_x*.npz")]
    assert len(names) == len(set(names)) == 6 and not list(parts.glob(".*.tmp"))
    ds = load_dataset(out, expect=DatasetSpec.load(cfg))
    assert ds.size == 18
    # the rows finished before the loss and those redone elsewhere: the same glances
    assert_same_glances(ds, load_dataset(local))


def test_a_wrong_address_is_a_clear_error(tmp_path: Path) -> None:
    cfg = tmp_path / "small.yaml"
    cfg.write_text(CONFIG)
    cmd = [str(resolve_executable("haptic_bringup", "collect_dataset")), "--out",
           str(tmp_path / "x.h5"), "--config", str(cfg), "--ray", "127.0.0.1:9"]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "no Ray cluster at '127.0.0.1:9'" in proc.stderr, proc.stderr
    print(f"wrong address reported after {time.monotonic() - t0:.1f} s")
    assert not list((tmp_path / "x.h5.parts").glob("o*_x*.npz"))


def test_a_node_without_the_workspace_and_a_full_cluster_are_clear_errors(
        ray_cluster, local_run, tmp_path: Path) -> None:
    cfg, _ = local_run
    exe = str(resolve_executable("haptic_bringup", "collect_dataset"))
    out = tmp_path / "x.h5"
    proc = subprocess.run([exe, "--out", str(out), "--config", str(cfg), "--ray",
                           ray_cluster.address, "--workers", "5"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "room for 2 robot stack(s)" in proc.stderr and "asked for 5" in proc.stderr

    # a node whose environment has no built workspace (what `ray start` outside
    # tools/ros_env.sh gives): its stack refuses to start, naming the node
    bare = ray_cluster.add_worker(env_vars={"AMENT_PREFIX_PATH": "/nonexistent"})
    try:
        proc = subprocess.run([exe, "--out", str(out), "--config", str(cfg), "--ray",
                               ray_cluster.address, "--workers", "3"],
                              capture_output=True, text=True, timeout=240)
    finally:
        ray_cluster.remove(bare)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "WorkspaceMissing" in proc.stderr and "haptic_launch" in proc.stderr, proc.stderr
    assert not list(out.parent.glob("x.h5.parts/o*_x*.npz"))
