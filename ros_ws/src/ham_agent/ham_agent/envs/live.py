"""`HapticGlance-v0` on the running graph: every step is one real `execute_glance` goal.

What must be running in the env's ROS domain (`domain_id`, default $ROS_DOMAIN_ID): the glance
controller's `execute_glance` action (`haptic_launch glance`, or the demo graph without the
agent) and, with `placement="sim"`, the simulator's `sim/place_object` service; with
`placement="operator"` a person places each episode's object (Enter at a terminal, else a call
of the env node's `operator/confirm` service, as `identify_cli --operator`).

Same spaces and step semantics as the cached backend (`envs/cached.py`), so a policy trained
there runs here unchanged; the class order is the shipped dataset's. The env owns its rclpy
context (it neither needs nor touches the process's default one, and installs no signal
handlers) and spins its node on a single-threaded executor in a daemon thread: the blocking
helpers of `haptic_common.spinning` with `node=` spin through rclpy's global executor, which
belongs to the default context, so the env waits with their thread form (`wait_future`).
Every wait is bounded: a missing graph is a RuntimeError naming the action and the domain.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import ap_gym
import numpy as np
import rclpy
from ham_learning.envs.spaces import (
    ACTION_REGULARISATION,
    NO_GLANCE,
    TAXELS,
    check_pose,
    observation_space,
    pose_space,
    time_step,
)
from haptic_common.glance_client import ACTION, GlanceClient, GlanceError, touched
from haptic_common.messages import msg_to_image
from haptic_common.operator import Operator
from haptic_common.spinning import spin, wait_future
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.paths import default_dataset_path
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.srv import PlaceObject
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

R = ExecuteGlance.Result
PLACE_SERVICE = "sim/place_object"
PLACE_TIMEOUT_S = 30.0  # s: placing resets the scene (~0.1 s); longer means it is gone
DISCOVERY_SETTLE_S = 1.0  # s: let the server discover us back before the first goal
_names = itertools.count()


def dataset_objects(path: str | Path | None = None) -> tuple[str, ...]:
    """The class order of the (shipped) dataset, read without loading its arrays."""
    import h5py

    with h5py.File(path or default_dataset_path(), "r") as h:
        return tuple(o.decode() if isinstance(o, bytes) else str(o) for o in h["objects"][()])


class _SpunOperator(Operator):
    """`Operator` on a node another thread spins: its non-interactive wait spins the node
    through rclpy's global executor (default context only), this one just waits."""

    def ask(self, message: str) -> None:
        if hasattr(self.stdin, "isatty") and self.stdin.isatty():
            super().ask(message)  # reads a line; no spinning
            return
        print(f"OPERATOR: {message}; then call {self.service.srv_name} (std_srvs/Trigger)",
              flush=True)
        self._confirmed = False
        deadline = time.monotonic() + self.timeout
        while not self._confirmed:
            if time.monotonic() > deadline:
                raise TimeoutError(f"nobody confirmed '{message}' in {self.timeout:g} s")
            time.sleep(0.05)


class LiveHapticGlanceEnv(ap_gym.ActiveClassificationEnv):
    """One episode at a time through the graph: place the object at reset, glance per step."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, glances: int = 10, zone: str = "zone_1",
                 objects: Sequence[str] | None = None, placement: str = "sim",
                 goal_timeout: float = 120.0, domain_id: int | None = None,
                 connect_timeout: float = 10.0) -> None:
        """`objects` None: the shipped dataset's classes (the cached env's order);
        `connect_timeout`: how long to wait for the graph before giving up."""
        if glances < 1:
            raise ValueError(f"glances must be >= 1, got {glances}")
        if placement not in ("sim", "operator"):
            raise ValueError(f"placement must be 'sim' or 'operator', got {placement!r}")
        self.objects = tuple(objects) if objects is not None else dataset_objects()
        if not self.objects or len(set(self.objects)) != len(self.objects):
            raise ValueError(f"objects must be distinct and non-empty, got {self.objects}")
        super().__init__(len(self.objects), pose_space())
        self.observation_space = observation_space()
        self.glances, self.zone, self.placement = glances, zone, placement
        self.goal_timeout = float(goal_timeout)
        self.domain_id = (int(os.environ.get("ROS_DOMAIN_ID", "0")) if domain_id is None
                          else int(domain_id))
        self._label: int | None = None
        self._t = 0
        self._thread: threading.Thread | None = None
        self._node: Node | None = None
        self._context: rclpy.Context | None = rclpy.Context()
        rclpy.init(context=self._context, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            self._node = Node(f"haptic_glance_env_{os.getpid()}_{next(_names)}",
                              context=self._context)
            self._glance = GlanceClient(self._node)  # spun by this env's thread
            self._place = (self._node.create_client(PlaceObject, PLACE_SERVICE)
                           if placement == "sim" else None)
            self._operator = _SpunOperator(self._node) if placement == "operator" else None
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self._node)
            self._thread = threading.Thread(target=spin, args=(self._executor,),
                                            name="haptic_glance_env", daemon=True)
            self._thread.start()
            self._connect(connect_timeout)
        except BaseException:
            self.close()
            raise

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.objects

    def _where(self) -> str:
        return (f"in ROS domain {self.domain_id}: is the graph up there (haptic_launch glance, "
                f"or the demo graph without the agent, with ROS_DOMAIN_ID={self.domain_id})?")

    def _connect(self, timeout: float) -> None:
        if not self._glance.wait_for_server(timeout):
            raise RuntimeError(f"no '{ACTION}' action server after {timeout:g} s "
                               f"{self._where()}")
        if self._place is not None and not self._place.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f"no '{PLACE_SERVICE}' service after {timeout:g} s "
                               f"{self._where()} (a real robot: placement='operator')")
        time.sleep(DISCOVERY_SETTLE_S)

    def _put(self, obj: str) -> None:
        if self._operator is not None:
            self._operator.ask(f"place the {obj} in {self.zone}")
            return
        assert self._place is not None
        future = self._place.call_async(PlaceObject.Request(object=obj, zone=self.zone))
        try:
            res = wait_future(future, PLACE_TIMEOUT_S, f"no answer from '{PLACE_SERVICE}'")
        except TimeoutError as exc:
            self._place.remove_pending_request(future)
            raise RuntimeError(f"{exc} {self._where()}") from None
        if not res.success:
            raise RuntimeError(f"placing {obj} in {self.zone}: {res.message}")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Draw the episode's object (as the cached env: one draw from `np_random`), or take
        `options["object"]` (a name or a class index), and place it."""
        super().reset(seed=seed)
        obj = (options or {}).get("object")
        if obj is None:
            label = int(self.np_random.integers(0, len(self.objects), 1)[0])
        elif isinstance(obj, str):
            if obj not in self.objects:
                raise ValueError(f"unknown object {obj!r}: one of {self.objects}")
            label = self.objects.index(obj)
        else:
            label = int(obj)
            if not 0 <= label < len(self.objects):
                raise ValueError(f"object index {obj} outside 0..{len(self.objects) - 1}")
        self._label = None  # a failed placement leaves no episode to step
        self._put(self.objects[label])
        self._label, self._t = label, 0
        return self._obs(np.zeros(TAXELS, np.float32), np.zeros(2, np.float32), NO_GLANCE), {}

    def _step(self, action: np.ndarray, prediction: np.ndarray):
        pose = check_pose(action)
        if pose.shape != (2,):
            raise ValueError(f"glance pose must have shape (2,), got {pose.shape}")
        if self._label is None:
            raise RuntimeError("reset() the env before stepping it")
        if self._t >= self.glances:
            raise RuntimeError(f"the episode ended after {self.glances} glances: reset() it")
        res = self._run_glance(float(pose[0]), float(pose[1]) * PHI_LIMIT)
        image = np.zeros(TAXELS, np.float32)
        if res.outcome == R.SUCCESS:
            image = msg_to_image(res.pressure)
            if image.shape != TAXELS:
                raise RuntimeError(f"'{ACTION}' sent a {image.shape} image, expected {TAXELS}")
        self._t += 1
        reward = -ACTION_REGULARISATION * float(np.linalg.norm(pose))
        return (self._obs(image, pose, int(res.outcome)), reward, self._t >= self.glances,
                False, {}, np.int64(self._label))

    def _run_glance(self, x: float, phi: float) -> ExecuteGlance.Result:
        """The glance's result (BUSY retried until the timeout, as the agent does); a glance
        that did not touch (INVALID, BUSY, ERROR, CANCELED) raises: no observation."""
        try:
            res = self._glance.glance(self.zone, x, phi, self.goal_timeout)
        except GlanceError as exc:
            raise RuntimeError(f"{exc} {self._where()}") from None
        if not touched(res):
            raise RuntimeError(f"'{ACTION}' x={x:+.3f} phi={phi:+.3f} in {self.zone} "
                               f"failed (outcome {res.outcome}): {res.message}")
        return res

    def _obs(self, pressure: np.ndarray, pose: np.ndarray, outcome: int) -> dict[str, Any]:
        """As the cached env's: fresh arrays, a 0-d time step, the outcome as an int."""
        return {"pressure": np.array(pressure, np.float32), "pose": np.array(pose, np.float32),
                "outcome": int(outcome),
                "time_step": np.asarray(time_step(self._t, self.glances), np.float32)}

    def close(self) -> None:
        """Stop spinning, destroy the node, shut the context down; safe to call twice."""
        if self._thread is not None:
            self._executor.shutdown(timeout_sec=5.0)
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._node is not None:
            self._node.destroy_node()
            self._node = None
        if self._context is not None:
            self._context.try_shutdown()
            self._context = None
        super().close()
