"""ham_online_eval over a two-node Ray cluster on this machine: `--ray ADDRESS --workers 2`
answers every presentation as the local `--workers 2` run does (the same deal to the stacks, the
same lockstep graph: the same labels, glances and outcomes); a wrong address and a graph file
a node cannot see are clear errors."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
from ham_agent.online_eval import read_csv
from haptic_bringup.processes import resolve_executable

# what a rerun of the same graph may change: the time, and the probability (with `message`,
# which prints it). A stack's first presentation repeats to the bit; from its second on the
# arm starts where the last one left it, which is not reproducible: five local runs gave
# presentation 2 p = 0.986 .. 0.999
LOOSE = ("wall_time", "probability", "message")
PROBABILITY_TOL = 0.05


def _run(*args: str, timeout: float = 400) -> subprocess.CompletedProcess:
    cmd = [str(resolve_executable("haptic_bringup", "ham_online_eval")), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          start_new_session=True)


def test_a_ray_evaluation_is_the_local_evaluation(ray_cluster, tmp_path: Path) -> None:
    a, b = tmp_path / "local", tmp_path / "ray"
    r = _run("--out", str(a), "--quick", "--workers", "2")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    r = _run("--out", str(b), "--quick", "--ray", ray_cluster.address, "--workers", "2")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "2 robot stack(s) on the Ray cluster" in r.stdout, r.stdout
    local, ray = read_csv(a / "results.csv"), read_csv(b / "results.csv")
    assert len(local) == len(ray) == 8
    assert all(row["success"] == "True" for row in ray), ray
    for x, y in zip(local, ray, strict=True):
        same = set(x) - set(LOOSE)  # label, glances_used, outcomes, success, correct, ...
        assert {k: x[k] for k in same} == {k: y[k] for k in same}
    p_local, p_ray = ([float(row["probability"]) for row in rows] for rows in (local, ray))
    assert p_ray[:2] == pytest.approx(p_local[:2], abs=1e-6)  # each stack's first
    dp = max(abs(x - y) for x, y in zip(p_local, p_ray, strict=True))
    print(f"largest probability difference, local vs Ray: {dp:.2e}")
    assert dp < PROBABILITY_TOL
    meta = json.loads((b / "summary.json").read_text())["meta"]
    assert meta["ray"] == ray_cluster.address and meta["workers"] == 2
    assert len(meta["hosts"]) == 2
    assert (b / "logs" / "ham_online_eval_stack0_graph.log").is_file()
    # the options are the run's, not where it ran: the local run's answers resume it
    r = _run("--out", str(a), "--quick", "--ray", "127.0.0.1:1", timeout=60)
    assert r.returncode == 0 and "8 already in" in r.stdout, r.stdout + r.stderr


def test_a_wrong_address_exits_2_quickly(tmp_path: Path) -> None:
    out = tmp_path / "e"
    t0 = time.monotonic()
    r = _run("--out", str(out), "--quick", "--ray", "127.0.0.1:1", timeout=60)
    took = time.monotonic() - t0
    assert r.returncode == 2, r.stdout + r.stderr
    assert "ham_online_eval: error: no Ray cluster at '127.0.0.1:1'" in r.stderr, r.stderr
    assert took < 30, f"the wrong address was reported after {took:.0f} s"
    assert not (out / "graph.yaml").exists()


def test_a_graph_file_the_node_cannot_see_is_named(tmp_path: Path) -> None:
    from haptic_bringup.robot_stack import RobotStack, StackFailure

    missing = tmp_path / "elsewhere" / "graph.yaml"
    with pytest.raises(StackFailure, match=f"no graph file {missing}"):
        RobotStack(str(missing), str(tmp_path / "logs"), "s0")
