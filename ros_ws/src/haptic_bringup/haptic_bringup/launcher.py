"""`haptic_launch`: start a node graph as separate processes and supervise it.

Replaces `ros2 launch` where only PyPI wheels exist: every node runs in its own process (DDS
between them), its output is streamed with a `[name]` prefix, SIGINT/SIGTERM stop all children
(SIGINT, then SIGTERM, then SIGKILL), and if a node dies the launcher stops the rest and exits
non-zero naming it. A node with `on_exit: shutdown` ends the graph successfully when it exits 0.

Exit codes: 0 clean (duration elapsed, signal, or an on_exit=shutdown node finished), 1 a node
failed, 2 bad graph or arguments.
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from haptic_bringup.emulation import with_emulator
from haptic_bringup.graph_spec import (
    DRIVERS,
    GraphError,
    GraphSpec,
    NodeSpec,
    load_graph,
    select_driver,
    with_recorder,
)
from haptic_bringup.processes import (
    ExecutableNotFound,
    check_domain_id,
    resolve_executable,
    ros_args,
    spawn,
    stop,
    write_overrides,
)

RECORDER_GRACE_S = 15.0  # s: closing a bag writes its last segment; never cut that short
DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
_COLOURS = ("36", "33", "35", "32", "34", "31")


def node_command(node: NodeSpec, overrides_dir: Path) -> list[str]:
    """The full command line of one node, `--ros-args` included."""
    if node.cmd:
        head = list(node.cmd)
    else:
        head = [str(resolve_executable(node.package or "", node.executable or ""))]
    params = list(node.params)
    if node.parameters:
        params.append(write_overrides(node.parameters, overrides_dir, node.name))
    return head + list(node.args) + ros_args(node.name, params, node.remappings)


def _pump(name: str, proc: subprocess.Popen, out: queue.Queue, prefix: str) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        out.put(f"{prefix} {line.rstrip()}")
    out.put(None)


class Launcher:
    """Runs one graph: start, stream logs, supervise, stop."""

    def __init__(self, graph: GraphSpec, env: dict[str, str], grace_s: float = 5.0) -> None:
        self.graph = graph
        self.env = env
        self.grace_s = grace_s
        self.procs: dict[str, subprocess.Popen] = {}
        self._lines: queue.Queue = queue.Queue()
        self._stop_reason: str | None = None
        colour = sys.stdout.isatty() and "NO_COLOR" not in os.environ
        width = max(len(n.name) for n in graph.nodes)
        self._prefix = {
            n.name: (
                f"\033[{_COLOURS[i % len(_COLOURS)]}m[{n.name:<{width}}]\033[0m"
                if colour
                else f"[{n.name:<{width}}]"
            )
            for i, n in enumerate(graph.nodes)
        }

    def request_stop(self, reason: str) -> None:
        """Ask the supervision loop to stop all nodes (signal-handler safe)."""
        self._stop_reason = self._stop_reason or reason

    def _log(self, msg: str) -> None:
        print(f"[haptic_launch] {msg}", flush=True)

    def _drain(self) -> None:
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                return
            if line is not None:
                print(line, flush=True)

    def run(self, duration_s: float = 0.0) -> int:
        """Start every node, supervise until done; returns the process exit code."""
        self._tmp = tempfile.TemporaryDirectory(prefix="haptic_launch_")
        tmp = Path(self._tmp.name)
        commands = {n.name: node_command(n, tmp) for n in self.graph.nodes}  # fail before start
        for node in self.graph.nodes:
            env = {**self.env, **node.env}
            proc = spawn(commands[node.name], env=env)
            self.procs[node.name] = proc
            threading.Thread(
                target=_pump, args=(node.name, proc, self._lines, self._prefix[node.name]),
                daemon=True,
            ).start()
            self._log(f"started {node.name} (pid {proc.pid}): {' '.join(commands[node.name])}")
        specs = {n.name: n for n in self.graph.nodes}
        deadline = time.monotonic() + duration_s if duration_s > 0 else None
        code = 0
        while self._stop_reason is None:
            self._drain()
            for name, proc in self.procs.items():
                rc = proc.poll()
                if rc is None:
                    continue
                if specs[name].on_exit == "done" and rc == 0:
                    self._drain()
                    self._log(f"{name} finished its job")
                    del self.procs[name]
                    break
                if specs[name].on_exit == "shutdown" and rc == 0:
                    self.request_stop(f"{name} finished")
                else:
                    code = 1
                    self._log(f"error: node '{name}' died with exit code {rc}; stopping the graph")
                    self.request_stop(f"{name} died")
                break
            if deadline is not None and time.monotonic() >= deadline:
                self.request_stop(f"duration of {duration_s:g} s elapsed")
            time.sleep(0.02)
        self._log(f"stopping ({self._stop_reason})")
        last = [n.name for n in self.graph.nodes if n.role == "recorder" and n.name in self.procs]
        stop([p for n, p in self.procs.items() if n not in last], grace_s=self.grace_s)
        self._drain()
        stop([self.procs[n] for n in last], grace_s=max(self.grace_s, RECORDER_GRACE_S))
        time.sleep(0.05)
        self._drain()
        for name, proc in self.procs.items():
            self._log(f"{name} exited with {proc.returncode}")
        self._tmp.cleanup()
        return code


def build_env(domain_id: int | None, discovery: str | None) -> dict[str, str]:
    """Child environment: the caller's, plus safe defaults (this host only) unless overridden."""
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(check_domain_id(domain_id))
    if discovery is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="haptic_launch", description=__doc__.split("\n")[0])
    parser.add_argument("graph", help="graph name (installed graphs/NAME.yaml) or a YAML path")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (0..232)")
    parser.add_argument(
        "--discovery", type=str.upper, choices=DISCOVERY_RANGES, default=None,
        help="ROS_AUTOMATIC_DISCOVERY_RANGE for the nodes (default: LOCALHOST)",
    )
    parser.add_argument("--duration", type=float, default=0.0, help="stop after S seconds")
    parser.add_argument("--grace", type=float, default=5.0, help="seconds from SIGINT to SIGTERM")
    parser.add_argument("--print", action="store_true", help="print the commands and exit")
    parser.add_argument("--driver", choices=DRIVERS, default="graph",
                        help="swap the graph's driver node: sim, mock (no physics), external "
                             "(a driver you run: wait for its topics) or graph (as written)")
    parser.add_argument("--emulate", action="store_true",
                        help="run the graph's real device drivers against the wire-level "
                             "emulators (haptic_emulators) on 127.0.0.1 instead of hardware")
    parser.add_argument("--record", nargs="?", const="out/bags", default=None, metavar="DIR",
                        help="record the session to a bag in DIR (default out/bags): "
                             "DIR/<graph>_<date-time>, printed as 'BAG <path>' at the end")
    args = parser.parse_args(list(argv) if argv is not None else None)
    bag: Path | None = None
    try:
        graph = select_driver(load_graph(args.graph), args.driver)
        env = build_env(args.domain_id, args.discovery)
        if args.emulate:
            graph = with_emulator(graph, int(env.get("ROS_DOMAIN_ID", "0")))
        if args.record is not None:
            from haptic_bag.recorder import default_bag_name  # only then: it loads rosbags

            bag = (Path(args.record) / default_bag_name(prefix=graph.path.stem)).absolute()
            if bag.exists():
                raise ValueError(f"bag {bag} exists already; not overwriting it")
            graph = with_recorder(graph, bag)
        if args.print:
            with tempfile.TemporaryDirectory() as tmp:
                for node in graph.nodes:
                    print(" ".join(node_command(node, Path(tmp))))
            return 0
        launcher = Launcher(graph, env, grace_s=args.grace)
    except (GraphError, ExecutableNotFound, ValueError) as exc:
        print(f"haptic_launch: error: {exc}", file=sys.stderr)
        return 2

    def on_signal(signum: int, _frame: object) -> None:
        launcher.request_stop(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(f"[haptic_launch] graph {graph.path.stem}: {graph.description}", flush=True)
    print(
        f"[haptic_launch] ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']}",
        flush=True,
    )
    try:
        code = launcher.run(duration_s=args.duration)
        if bag is not None:
            if (bag / "metadata.yaml").exists():
                print(f"BAG {bag}", flush=True)
            else:
                print(f"haptic_launch: error: the recorder wrote no complete bag at {bag}",
                      file=sys.stderr)
                code = code or 1
        return code
    except ExecutableNotFound as exc:
        print(f"haptic_launch: error: {exc}", file=sys.stderr)
        stop(list(launcher.procs.values()))
        return 2


if __name__ == "__main__":
    sys.exit(main())
