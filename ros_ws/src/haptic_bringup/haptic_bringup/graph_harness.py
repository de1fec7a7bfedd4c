"""Graph harness for tests and benchmarks: real ROS nodes in separate processes, one fresh
ROS_DOMAIN_ID per graph.

Why a lease file per domain id: pytest runs (and CI jobs) on one host must never see each
other's nodes; an flock'ed file per id makes the choice exclusive across processes, and the
kernel drops the lock if the test process dies.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from haptic_bringup.graph_spec import share_dir
from haptic_bringup.processes import (
    DomainLease,
    resolve_executable,
    ros_args,
    spawn,
    stop,
    write_overrides,
)

# Fast DDS over UDPv4 on the loopback interface only, no shared memory. The range
# is SUBNET because rmw_fastrtps sets its own transports, SHM included, for LOCALHOST (ignoring
# profiles and FASTDDS_BUILTIN_TRANSPORTS); the profile keeps every socket on 127.0.0.1, so
# nothing leaves the host and the leased domain ids still keep runs apart. For graphs whose
# nodes are SIGSTOPped or SIGKILLed: on SHM a resumed or restarted node could stay deaf (likely
# Fast DDS replacing a port whose process missed its health check; eProsima/Fast-DDS#5053).
DDS_UDP_ONLY = {
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
    "ROS_STATIC_PEERS": "127.0.0.1",
    "FASTRTPS_DEFAULT_PROFILES_FILE": str(share_dir("haptic_bringup") / "config/udp_loopback.xml"),
}


class RosGraph:
    """Starts nodes as processes in one domain and gives the test its own node to talk to them."""

    def __init__(self, log_dir: Path, env: Mapping[str, str] | None = None) -> None:
        """`env`: variables for every node of the graph and for the test's own participant
        (set while it is created: rcl and Fast DDS read them then), e.g. DDS_UDP_ONLY."""
        self._lease = DomainLease()
        self.domain_id = self._lease.domain_id
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen] = {}
        self.env = {
            **os.environ,
            "ROS_DOMAIN_ID": str(self.domain_id),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "PYTHONUNBUFFERED": "1",
            "RCUTILS_COLORIZED_OUTPUT": "0",
            **(env or {}),
        }
        saved = {k: os.environ.get(k) for k in (env or {})}
        os.environ.update(env or {})
        try:
            self.context = rclpy.Context()
            rclpy.init(context=self.context, domain_id=self.domain_id)
            self.node: Node = rclpy.create_node(
                f"test_harness_{os.getpid()}", context=self.context
            )
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    # -- processes -------------------------------------------------------------------------
    def start(
        self,
        name: str,
        package: str | None = None,
        executable: str | None = None,
        cmd: Sequence[str] = (),
        params: Sequence[str | os.PathLike] = (),
        parameters: Mapping[str, object] | None = None,
        env: Mapping[str, str] | None = None,
        remappings: Mapping[str, str] | None = None,
    ) -> subprocess.Popen:
        """Start one node process (installed package/executable, or any `cmd`); `remappings`
        as a graph file's (`-r from:=to`)."""
        head = list(cmd) if cmd else [str(resolve_executable(package or "", executable or ""))]
        files = list(params)
        if parameters:
            files.append(write_overrides(parameters, self.log_dir, name))
        log = open(self.log_dir / f"{name}.log", "w")  # noqa: SIM115 - closed in close()
        proc = spawn(head + ros_args(name, files, remappings), env={**self.env, **(env or {})},
                     stdout=log)
        proc.log_file = log  # type: ignore[attr-defined]
        self.procs[name] = proc
        return proc

    def start_glance_stack(self, sim_parameters: dict | None = None) -> None:
        """The robot stack as `haptic_launch glance` runs it: sim (lockstep, with the glance
        graph's sim parameters, updated by `sim_parameters`) + Cartesian controller + glance
        controller, each with its package's YAML."""
        from haptic_bringup.graph_spec import load_graph, share_dir

        sim = next(n for n in load_graph("glance").nodes if n.name == "haptic_sim")
        self.start("haptic_sim", "haptic_sim", "sim_node",
                   params=[share_dir("haptic_sim") / "config/sim.yaml"],
                   parameters={**sim.parameters, **(sim_parameters or {})})
        ctrl = share_dir("haptic_glance_controller") / "config"
        self.start("cartesian_impedance_controller", "haptic_glance_controller",
                   "cartesian_controller_node",
                   params=[ctrl / "cartesian_impedance_controller.yaml"])
        self.start("glance_controller", "haptic_glance_controller", "glance_node",
                   params=[ctrl / "glance_controller.yaml"])

    def log(self, name: str) -> str:
        """What a node printed so far (for assertions and failure messages)."""
        return (self.log_dir / f"{name}.log").read_text(errors="replace")

    def stop(self, name: str) -> int | None:
        """Stop one node (SIGINT first) and return its exit code."""
        proc = self.procs[name]
        stop([proc])
        return proc.returncode

    def kill(self, name: str) -> None:
        """SIGKILL one node (a crash, not a stop) and forget it, so waits don't flag it."""
        proc = self.procs.pop(name)
        proc.kill()
        proc.wait(timeout=10)
        proc.log_file.close()  # type: ignore[attr-defined]

    def close(self) -> None:
        """Stop every node, always; then shut the test's own ROS context down."""
        try:
            stop(list(self.procs.values()), grace_s=3.0)
            for proc in self.procs.values():
                proc.log_file.close()  # type: ignore[attr-defined]
        finally:
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)
            self._lease.release()

    # -- waiting and talking ---------------------------------------------------------------
    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin the test node until `predicate()`; fail with `what` and the logs on timeout."""
        deadline = time.monotonic() + timeout
        while not predicate():
            for name, proc in self.procs.items():
                if proc.poll() is not None:
                    raise AssertionError(
                        f"node '{name}' exited ({proc.returncode}) while waiting for {what}:\n"
                        f"{self.log(name)[-3000:]}"
                    )
            if time.monotonic() > deadline:
                logs = "\n".join(f"--- {n} ---\n{self.log(n)[-1500:]}" for n in self.procs)
                raise AssertionError(f"timed out after {timeout} s waiting for {what}\n{logs}")
            self.executor.spin_once(timeout_sec=0.02)

    def wait_for_nodes(self, names: Sequence[str], timeout: float = 20.0) -> None:
        """Wait until every named node is discovered in this domain."""
        def seen() -> bool:
            return set(names) <= set(self.node.get_node_names())

        self.spin_until(seen, timeout, f"nodes {list(names)}")

    def client(self, srv_type: type, name: str, timeout: float = 20.0):
        """A service client whose server is already available."""
        client = self.node.create_client(srv_type, name)
        self.spin_until(client.service_is_ready, timeout, f"service {name}")
        # Ready on this side is not matched on the server's: a first response sent before the
        # server has discovered this client's reply reader is dropped ("failed to send response
        # (timeout)"), and the call waits out its timeout. Give discovery a moment.
        deadline = time.monotonic() + 0.3
        self.spin_until(lambda: time.monotonic() >= deadline, 5, "discovery to settle")
        return client

    def call(self, client, request, timeout: float = 20.0):
        """Call a service and spin until the response arrives (no spin_until_future_complete,
        whose cost grows with every call on one executor)."""
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f"response from {client.srv_name}")
        return future.result()

    def action_client(self, action_type: type, name: str, timeout: float = 20.0):
        """An action client whose server is already available, and has had a moment to discover
        the client back: a goal sent the instant the client sees the server can lose its
        acceptance ("failed to send response (timeout)" in the server, seen once in ~20 runs
        of a loaded suite), and the test would wait for an answer that never comes."""
        client = ActionClient(self.node, action_type, name)
        self.spin_until(client.server_is_ready, timeout, f"action {name}")
        settle = time.monotonic() + 1.0
        self.spin_until(lambda: time.monotonic() > settle, 5.0, "discovery to settle")
        return client

    def send_goal(self, client, goal, timeout: float = 20.0, feedback=None):
        """Send a goal, spin until it is accepted; its goal handle."""
        future = client.send_goal_async(goal, feedback_callback=feedback)
        self.spin_until(future.done, timeout, f"goal acceptance by {client._action_name}")
        handle = future.result()
        assert handle.accepted, f"{client._action_name} rejected the goal"
        return handle

    def result(self, handle, timeout: float = 20.0):
        """Spin until the goal's result: (result message, GoalStatus code)."""
        future = handle.get_result_async()
        self.spin_until(future.done, timeout, "the action result")
        res = future.result()
        return res.result, res.status

    def run_action(self, client, goal, timeout: float = 20.0, feedback=None):
        """Send a goal and wait for it: (result message, GoalStatus code)."""
        return self.result(self.send_goal(client, goal, timeout, feedback), timeout)
