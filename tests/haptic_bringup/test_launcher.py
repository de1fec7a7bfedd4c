"""The launcher supervises real processes: failures name the node, signals stop everything."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

NODES = Path(__file__).resolve().parents[1] / "nodes"
SERVER = f"[{sys.executable}, {NODES / 'echo_glance_server.py'}]"


def write_graph(tmp_path: Path, nodes: str) -> Path:
    path = tmp_path / "graph.yaml"
    path.write_text("description: test graph\nnodes:\n" + nodes)
    return path


def launch(graph: Path, domain_id: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        ["haptic_launch", str(graph), "--domain-id", str(domain_id), "--grace", "3", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )


def child_pids(output: str) -> list[int]:
    return [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", output)]


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie awaiting its reaper counts as gone
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(") ")[1][0] != "Z"


def test_a_dying_node_fails_the_graph_and_stops_the_rest(tmp_path, ros_graph):
    graph = write_graph(
        tmp_path,
        f"  - {{name: server, cmd: {SERVER}}}\n"
        f"  - {{name: crasher, cmd: [{sys.executable}, -c, 'import time,sys; time.sleep(1.5);"
        " sys.exit(3)']}\n",
    )
    proc = launch(graph, ros_graph.domain_id)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert "error: node 'crasher' died with exit code 3" in out
    assert len(child_pids(out)) == 2
    assert not any(alive(pid) for pid in child_pids(out))


def test_sigint_stops_all_children_cleanly(tmp_path, ros_graph):
    nodes = f"  - {{name: a, cmd: {SERVER}}}\n  - {{name: b, cmd: {SERVER}}}\n"
    graph = write_graph(tmp_path, nodes)
    proc = launch(graph, ros_graph.domain_id)
    time.sleep(2.5)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert "stopping (SIGINT)" in out
    pids = child_pids(out)
    assert len(pids) == 2 and not any(alive(pid) for pid in pids)


def test_children_die_with_a_killed_launcher(tmp_path, ros_graph):
    graph = write_graph(tmp_path, f"  - {{name: a, cmd: {SERVER}}}\n")
    proc = launch(graph, ros_graph.domain_id)
    line = proc.stdout.readline()
    while "started a" not in line:
        line = proc.stdout.readline()
    pid = child_pids(line)[0]
    proc.kill()
    proc.wait(timeout=10)
    deadline = time.monotonic() + 10
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(pid), "the node outlived its SIGKILLed launcher"


def test_duration_ends_the_graph_with_success(tmp_path, ros_graph):
    graph = write_graph(tmp_path, f"  - {{name: a, cmd: {SERVER}}}\n")
    proc = launch(graph, ros_graph.domain_id, "--duration", "2")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert "duration of 2 s elapsed" in out


@pytest.mark.parametrize(
    ("nodes", "message"),
    [
        ("  - {name: x, package: haptic_bringup, executable: no_such_node}\n",
         "no executable 'no_such_node' in package 'haptic_bringup'"),
        ("  - {name: x, package: no_such_pkg, executable: y}\n", "package 'no_such_pkg'"),
        ("  - {name: x}\n", "give either package+executable or cmd"),
        ("  - {name: x, cmd: ['true'], on_exit: maybe}\n", "on_exit must be one of"),
        ("  - {name: x, cmd: ['true']}\n  - {name: x, cmd: ['true']}\n",
         "node names must be unique"),
        ("  - {name: x, cmd: ['true'], params: [missing.yaml]}\n", "file not found: missing.yaml"),
    ],
)
def test_bad_graphs_are_rejected_before_anything_starts(tmp_path, nodes, message):
    graph = write_graph(tmp_path, nodes)
    out = subprocess.run(["haptic_launch", str(graph)], capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert message in out.stderr
    assert "started" not in out.stdout


def test_domain_id_out_of_range_is_rejected(tmp_path):
    graph = write_graph(tmp_path, "  - {name: x, cmd: ['true']}\n")
    out = subprocess.run(["haptic_launch", str(graph), "--domain-id", "233"],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and "0..232" in out.stderr


def test_unknown_graph_name_lists_the_installed_ones():
    out = subprocess.run(["haptic_launch", "nope"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert "unknown graph 'nope'" in out.stderr and "demo" in out.stderr


def test_params_overrides_win_over_params_files(tmp_path):
    """`parameters:` must beat the node's own params file (rcl would let the file win over -p)."""
    graph = write_graph(
        tmp_path,
        "  - {name: graph_monitor, package: haptic_bringup, executable: graph_monitor,\n"
        "     params: [pkg://haptic_bringup/config/common.yaml,\n"
        "              pkg://haptic_bringup/config/graph_monitor.yaml],\n"
        "     parameters: {duration: 1.5, settle_time: 0.5}, on_exit: shutdown}\n",
    )
    start = time.monotonic()
    out = subprocess.run(["haptic_launch", str(graph), "--domain-id", "0"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "graph_monitor finished" in out.stdout
    assert time.monotonic() - start < 20
