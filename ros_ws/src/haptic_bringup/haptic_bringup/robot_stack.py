"""One long-lived robot stack and its client, in one process: what a Ray actor holds.

`RobotStack` leases a ROS domain on the machine it runs on, starts `haptic_launch GRAPH` there
(localhost discovery: stacks on other machines, or in other domains, never see it) and talks
to it from an rclpy node of its own, with the same clients `dataset_collector` and
`online_eval_client` use: place an object, run a glance, record a dataset row, run an
identification. It has no Ray in it (haptic_bringup.cluster makes it an actor), so it runs and
is tested as a plain object too.

A stack whose graph exits, or that stops answering, raises StackFailure naming its log on its
machine; the caller (the cluster scheduler) gives its work to another stack.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

WAIT_S = 60.0  # s: a fresh graph's actions and services come up in ~3-10 s on 2 cores


class StackFailure(RuntimeError):
    """The stack's graph is gone or did not answer (the message names its log)."""


class WorkspaceMissing(RuntimeError):
    """This machine has no built haptic-glance workspace on AMENT_PREFIX_PATH."""


class RobotStack:
    """`haptic_launch graph` + an rclpy client node in a leased ROS domain on this machine."""

    def __init__(self, graph: str, logs: str, name: str, timeout: float = 90.0,
                 wait_s: float = WAIT_S) -> None:
        from .processes import DomainLease, ExecutableNotFound, resolve_executable, spawn

        try:
            launch = resolve_executable("haptic_bringup", "haptic_launch")
        except ExecutableNotFound as exc:
            raise WorkspaceMissing(f"{socket.gethostname()}: {exc}") from None
        self.name, self.timeout, self.host = name, timeout, socket.gethostname()
        if Path(graph).suffix in (".yaml", ".yml") and not Path(graph).is_file():
            # a path on the driver's machine that this one does not see
            raise StackFailure(f"robot stack {name} on {self.host}: no graph file {graph} on "
                               "this machine (it must be on a filesystem every node sees)")
        self.lease = DomainLease()
        self.domain_id = self.lease.domain_id
        self.logs = Path(logs)
        self.logs.mkdir(parents=True, exist_ok=True)
        self.graph_log_path = self.logs / f"{name}_graph.log"
        # the ROS environment of this process, before rclpy reads it
        os.environ.update({"ROS_DOMAIN_ID": str(self.domain_id),
                           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                           "PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0"})
        self._log = open(self.graph_log_path, "a")  # noqa: SIM115
        self.graph = spawn([str(launch), graph], env=dict(os.environ), stdout=self._log)
        self.glances = 0  # glances of the call running (read by progress polls)
        self._lock = threading.Lock()
        self._node = None
        try:
            self._start_client(wait_s)
        except BaseException:
            self.stop()
            raise

    # ------------------------------------------------------------------ client side
    def _start_client(self, wait_s: float) -> None:
        import rclpy
        from ham_agent.collector_node import Collector
        from haptic_msgs.action import IdentifyObject
        from rclpy.action import ActionClient
        from rclpy.node import Node

        # the default context: the blocking call helpers spin the global executor, and a
        # stack is alone in its process (one Ray actor each)
        if not rclpy.ok():
            rclpy.init(args=[])
        self._node = Node(f"robot_stack_{os.getpid()}")
        self.collector = Collector(self._node, self.timeout)
        self._identify = ActionClient(self._node, IdentifyObject, "identify_object")
        deadline = time.monotonic() + wait_s
        while not self.collector.glance.wait_for_server(0.5):
            self._check_graph()
            if time.monotonic() > deadline:
                raise StackFailure(self._failure(f"no execute_glance after {wait_s:g} s"))
        self.collector.wait(max(1.0, deadline - time.monotonic()))
        time.sleep(0.3)  # a first request sent before the server matched its reply is lost

    def _check_graph(self) -> None:
        if self.graph.poll() is not None:
            raise StackFailure(self._failure(f"its graph exited ({self.graph.returncode})"))

    def _failure(self, what: str) -> str:
        tail = ""
        try:
            tail = self.graph_log_path.read_text()[-1500:]
        except OSError:
            pass
        return (f"robot stack {self.name} on {self.host} (ROS domain {self.domain_id}): {what}; "
                f"log {self.graph_log_path}\n{tail}")

    def info(self) -> dict[str, Any]:
        """Where this stack runs."""
        return {"name": self.name, "host": self.host, "pid": os.getpid(),
                "domain_id": self.domain_id, "graph_log": str(self.graph_log_path)}

    def provenance(self) -> dict[str, Any]:
        """The code, configuration and versions this machine records with (collect_dataset's
        provenance): a driver refuses stacks whose machine differs from its own."""
        from .provenance import provenance

        return provenance()

    def glances_done(self) -> int:
        """Glances of the call running so far (a progress poll, from another thread)."""
        return self.glances

    def alive(self) -> bool:
        return self.graph.poll() is None

    def _guard(self, fn, *args):
        from ham_agent.collector_node import GraphFailure

        self._check_graph()
        try:
            with self._lock:
                self.glances = 0
                return fn(*args)
        except GraphFailure as exc:
            raise StackFailure(self._failure(str(exc))) from None

    # ------------------------------------------------------------------ the work
    def sim_info(self) -> dict[str, Any]:
        """driver/info and sim/info, as dataset_collector writes them to sim_info.json."""
        return self._guard(self.collector.sim_info)

    def place(self, obj: str, zone: str, dx: float = 0.0, dy: float = 0.0,
              dyaw: float = 0.0) -> None:
        from ham_learning.refine import Placement

        def place() -> None:
            self._placed(obj, zone, Placement(-1, dx, dy, dyaw))
            if (dx, dy, dyaw) == (0.0, 0.0, 0.0):  # record_row need not place it again
                self.collector.placed = (obj, zone)

        self._guard(place)

    def glance(self, zone: str, x: float, phi: float) -> dict[str, Any]:
        """One execute_glance (retried as the collector retries): outcome, message, pressure
        (16 x 16 list), peak force."""
        from haptic_common.messages import msg_to_image

        def glance() -> dict[str, Any]:
            res = self.collector.glance_once(zone, x, phi)
            self.glances += 1
            return {"outcome": int(res.outcome), "message": res.message,
                    "pressure": msg_to_image(res.pressure).tolist() if res.pressure.data
                    else [], "peak_force": float(res.peak_force)}

        return self._guard(glance)

    def record_row(self, spec: dict[str, Any], obj: int, ix: int):
        """One row of the dataset grid `spec` (DatasetSpec fields), as dataset_collector
        records it: a haptic_dataset.dataset.Row."""
        from haptic_dataset.dataset import DatasetSpec

        s = DatasetSpec(**spec)

        def on_glance() -> None:
            self.glances += 1

        return self._guard(self.collector.record_row, s, obj, ix, on_glance)

    def identify(self, presentation: dict[str, Any], timeout: float = 300.0) -> dict[str, Any]:
        """One presentation of the online evaluation (needs ham_agent in the graph): place,
        identify_object; the Answer as a dict."""
        from ham_agent.online_eval import Presentation
        from ham_agent.online_eval_client import GraphFailure, present

        p = Presentation(**presentation)

        def run() -> dict[str, Any]:
            if not self._identify.wait_for_server(timeout_sec=5.0):
                raise StackFailure(self._failure("no identify_object (is ham_agent in the "
                                                 "graph?)"))
            try:
                a = present(self._node, self.collector.place, self._identify, p, timeout)
            except GraphFailure as exc:
                raise StackFailure(self._failure(str(exc))) from None
            self.glances += a.glances_used
            self.collector.placed = None
            return asdict(a)

        return self._guard(run)

    # ------------------------------------------------------------------ refinement
    def _policy(self, model_cfg: dict[str, Any], state: dict[str, Any], version: int):
        """The learner's model at `version` (built once per version: an update's episodes
        share it)."""
        if getattr(self, "_model_version", None) != version:
            from ham_learning.model import HAM, HamConfig

            model = HAM(HamConfig(**model_cfg))
            model.load_state_dict(state)
            self._model, self._model_version = model.eval(), version
        return self._model

    def _image_at(self, zone: str):
        import numpy as np
        from haptic_common.messages import msg_to_image
        from haptic_msgs.action import ExecuteGlance

        def glance(x: float, phi: float):
            res = self.collector.glance_once(zone, x, phi)
            self.glances += 1
            if res.outcome != ExecuteGlance.Result.SUCCESS:
                return np.zeros((16, 16), np.float32)
            return msg_to_image(res.pressure)

        return glance

    def _placed(self, obj: str, zone: str, p: Any) -> None:
        """`obj` in `zone` at placement `p`'s offsets (sim/place_object)."""
        from ham_agent.collector_node import GraphFailure
        from haptic_msgs.srv import PlaceObject

        res = self.collector.call(self.collector.place, PlaceObject.Request(
            object=obj, zone=zone, dx=p.dx, dy=p.dy, dyaw=p.dyaw))
        if not res.success:
            raise GraphFailure(f"placing {obj} in {zone}: {res.message}")
        self.collector.placed = None

    def refine_episode(self, model_cfg: dict[str, Any], state: dict[str, Any], version: int,
                       zone: str, names: list[str], job: Any, matmul: str = "float32"):
        """One sampled-policy episode of a refinement (ham_learning.refine.EpisodeJob): the
        object placed, the glances where the policy sends them; an EpisodeRecord."""
        from ham_learning.refine import policy_episode

        def run():
            self._placed(names[job.placement.obj], zone, job.placement)
            return policy_episode(self._policy(model_cfg, state, version),
                                  self._image_at(zone), job.noise, matmul)

        return self._guard(run)

    def refine_answer(self, model_cfg: dict[str, Any], state: dict[str, Any], version: int,
                      zone: str, names: list[str], placement: Any, glances: int,
                      matmul: str = "float32") -> int:
        """A greedy identification of the placed object (a refinement's evaluation)."""
        from ham_learning.refine import greedy_answer

        def run() -> int:
            self._placed(names[placement.obj], zone, placement)
            return greedy_answer(self._policy(model_cfg, state, version),
                                 self._image_at(zone), glances, matmul)

        return self._guard(run)

    def stop(self) -> None:
        """The client node, the graph (SIGINT, then harder) and the domain lease."""
        from .processes import stop

        if self._node is not None:
            self._node.destroy_node()
            self._node = None
            import rclpy

            rclpy.try_shutdown()
        stop([self.graph], grace_s=5.0)
        self._log.close()
        self.lease.release()
