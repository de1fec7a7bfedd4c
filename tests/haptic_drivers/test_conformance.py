"""The driver conformance suite passes for every driver in the repo and fails, naming the
clause, for a deliberately broken one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

NODES = Path(__file__).resolve().parents[1] / "nodes"


def conformance(graph: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["driver_conformance", graph, *args], capture_output=True,
                          text=True, timeout=240)


@pytest.mark.parametrize("graph", ["driver_sim", "driver_mock"])
def test_the_repos_drivers_meet_the_contract(graph: str) -> None:
    out = conformance(graph, "--allow-motion")
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "8 passed" in out.stdout


def test_without_allow_motion_nothing_is_commanded(tmp_path) -> None:
    out = conformance("driver_mock")
    assert out.returncode == 0, out.stdout[-3000:]
    assert "5 passed, 3 skipped" in out.stdout and "--allow-motion" in out.stdout


def test_a_broken_driver_fails_naming_the_violated_clauses(tmp_path) -> None:
    graph = tmp_path / "broken.yaml"
    graph.write_text("description: a broken driver\nnodes:\n"
                     f"  - {{name: mock_driver, cmd: [{sys.executable}, "
                     f"{NODES / 'broken_driver.py'}]}}\n")
    out = conformance(str(graph), "--allow-motion")
    assert out.returncode != 0
    assert "[C3] /ft_sensor/wrench frame_id must be 'ft_sensor'" in out.stdout, out.stdout[-3000:]
    assert "[C6] a command with NaN was not rejected" in out.stdout, out.stdout[-3000:]
    assert "3 failed" in out.stdout or "2 failed" in out.stdout, out.stdout[-2000:]


def test_an_unknown_graph_is_a_clear_error() -> None:
    out = conformance("no_such_graph")
    assert out.returncode == 2 and "no_such_graph" in out.stderr
