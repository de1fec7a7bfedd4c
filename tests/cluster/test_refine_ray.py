"""refine_cluster: a refinement whose episodes and identifications run on two robot stacks of
the two-node Ray cluster, through the real graphs; the refined checkpoint and its metadata."""

from __future__ import annotations

import subprocess
from pathlib import Path

import torch
from ham_learning.checkpoint import load_checkpoint
from ham_learning.paths import default_models_dir
from haptic_bringup.processes import resolve_executable


def test_a_refinement_over_two_stacks(ray_cluster, tmp_path: Path) -> None:
    cmd = [str(resolve_executable("haptic_bringup", "refine_cluster")), "--ray",
           ray_cluster.address, "--workers", "2", "--zone", "zone_1", "--glances", "1",
           "--budget", "4", "--batch", "2", "--eval", "1", "--validate", "1",
           "--validate-every", "1", "--seed", "3", "--out", str(tmp_path)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "2 robot stack(s) on the Ray cluster" in text, text
    assert "4 glances, 4 episodes, 2 updates on 2 stack(s)" in text, text
    refined, meta = load_checkpoint(tmp_path / "ham_g01.pt")
    r = meta["refined"]
    assert r["stacks"] == 2 and r["budget"] == 4 and r["total_updates"] == 2
    assert 0.75 <= r["accuracy_before"] <= 1.0  # the shipped 1-glance model, live, greedy
    assert 0.0 <= r["accuracy_after"] <= 1.0 and 0.0 <= r["validation_accuracy"] <= 1.0
    shipped, _ = load_checkpoint(default_models_dir() / "ham_g01.pt")
    same = all(torch.equal(a, b) for a, b in zip(refined.state_dict().values(),
                                                 shipped.state_dict().values(), strict=True))
    assert same == (meta["updates"] == 0)  # a served update is a changed model
    assert sorted(p.name for p in (tmp_path / "logs").glob("*_graph.log")) == [
        "refine_cluster_stack0_graph.log", "refine_cluster_stack1_graph.log"]


def test_bad_arguments_change_nothing(tmp_path: Path) -> None:
    exe = str(resolve_executable("haptic_bringup", "refine_cluster"))
    for extra, why in ((["--zone", "zone_9"], "zone_9"), (["--glances", "11"], "ham_g11"),
                       (["--jitter", "0.5,5"], "jitter must be in")):
        proc = subprocess.run([exe, "--ray", "127.0.0.1:9", "--out", str(tmp_path), *extra],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and why in proc.stderr, proc.stderr
    assert not list(tmp_path.iterdir())
