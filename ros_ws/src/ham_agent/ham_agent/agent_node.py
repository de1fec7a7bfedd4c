"""`ham_agent`: identifies the object in a zone online with a trained HAM.

The `identify_object` action (haptic_msgs/action/IdentifyObject, goal: zone, num_glances,
confidence) loads the model trained for that many glances (shipped in ham_learning/models, or
`models_dir`) and runs ham_learning.identify (the HAM's episode step API, the calls training
makes on the dataset) against the robot: each pose runs as an `execute_glance` goal, and its
pressure image (all-zero for a failed glance, as in the dataset) is folded into the LSTM.
After each glance it publishes the belief (feedback and `ham/belief`); after the last it
answers with the most probable object. Stop when sure: with a confidence, the identification
ends at the first glance whose top probability reaches it (`ham_eval --stop-when-sure` measures
the rules offline; `num_glances` 0 runs the node's default rule). A cancel stops after the
current glance.

The `train_ham` action (haptic_msgs/action/TrainHam) trains a model for one glance count with
`ham_learning.trainer.train`, the trainer `ham_train` runs, on a thread of its own (identifications
go on meanwhile, with the model they had); feedback every FEEDBACK_STEPS steps and at each
evaluation. The new model is then served for that glance count. A cancel ends the training
between two steps, its state kept in the checkpoint's `.resume` file (the same goal resumes).

The `refine_ham` action (haptic_msgs/action/RefineHam; simulation) goes on training a model
on live glances (ham_learning.refine: REINFORCE, the training's loss): the node places a random
object with placement jitter (sim/place_object), runs a sampled-policy episode through
execute_glance, and updates every `batch` episodes within a budget of glances; greedy
identifications before and after measure it. With validation placements (fixed, scored at the
start, every `validate_every` updates and at the end) the best-scoring snapshot is written and
served (BestSnapshot); without, a checkpoint every CHECKPOINT_UPDATES updates and the last one
served. Training and refinement share one slot.

Threads: the execute_glance action client lives on a helper node (with the process's remaps)
spun by its own executor, so the action's execute callback can wait for glances without
starving anything (see haptic_common.spinning).

Glances go through haptic_common.glance_client (acceptance, liveness by feedback, BUSY
retried, every wait bounded): a lost glance controller ends the identification at once,
aborted, naming it.
"""

from __future__ import annotations

import copy
import sys
import threading
import time
from pathlib import Path

import numpy as np
import torch
from ham_learning.arithmetic import resolve_matmul
from ham_learning.checkpoint import CheckpointError
from ham_learning.identify import GlanceStep, identify
from ham_learning.model import HAM, HamConfig
from ham_learning.paths import default_models_dir, model_name
from ham_learning.refine import (
    RefineCancelled,
    RefineConfig,
    RefinedCheckpoint,
    RefineSession,
)
from ham_learning.resume import ResumeError, TrainingInterrupted
from ham_learning.train_config import TrainConfig, load_config
from ham_learning.trainer import train
from haptic_common.glance_client import GlanceClient, GlanceError, touched
from haptic_common.messages import msg_to_image
from haptic_common.spinning import (
    build,
    helper_node,
    init,
    spin_with_helper,
    wait_future,
)
from haptic_dataset.dataset import DatasetError, load_dataset
from haptic_dataset.paths import default_dataset_path
from haptic_msgs.action import ExecuteGlance, IdentifyObject, RefineHam, TrainHam
from haptic_msgs.msg import ObjectBelief
from haptic_msgs.srv import PlaceObject
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from .goals import serve_goal
from .model_store import ModelStore
from .refine_runner import NodeRunner

R = ExecuteGlance.Result
FEEDBACK_STEPS = 25  # train_ham: feedback every this many steps (and at every evaluation)
CHECKPOINT_UPDATES = 10  # refine_ham without validation: a checkpoint every this many updates
VALIDATE_UPDATES = 25  # refine_ham: validation every this many updates (a goal's 0)
MAX_PRESENTATIONS = 100  # refine_ham: eval and validation placements per object (drawn up
# front; each costs `glances` glances per evaluation or validation)
PLACE_TIMEOUT_S = 10.0  # s wall for a sim/place_object answer


class RefineError(RuntimeError):
    """A refine_ham goal that cannot run (too many placements, no simulator to place
    objects); RefineSession checks the rest (ValueError)."""


def default_train_dir() -> Path:
    """$ROS_HOME/ham_agent/models (ROS_HOME defaults to ~/.ros): writable, unlike an install."""
    import os

    return Path(os.environ.get("ROS_HOME") or Path.home() / ".ros") / "ham_agent" / "models"


class GlanceFailed(RuntimeError):
    """execute_glance did not answer, or answered INVALID/BUSY/ERROR."""


class AgentNode(Node):
    def __init__(self) -> None:
        super().__init__("ham_agent")
        models = self.declare_parameter("models_dir", "").value
        self.models = ModelStore(Path(models) if models else default_models_dir())
        self.default_glances = int(self.declare_parameter("default_glances", 4).value)
        self.default_confidence = float(self.declare_parameter("default_confidence", 0.95).value)
        if not 0.0 <= self.default_confidence <= 1.0:  # NaN fails too
            raise ValueError(f"default_confidence must be in [0, 1] (0 = off), got "
                             f"{self.default_confidence}")
        self.policy = self.declare_parameter("policy", "greedy").value
        self.glance_timeout = float(self.declare_parameter("glance_timeout", 60.0).value)
        seed = int(self.declare_parameter("seed", 0).value)
        train_dir = self.declare_parameter("train_dir", "").value
        self.train_dir = Path(train_dir) if train_dir else default_train_dir()
        if self.policy not in ("greedy", "sample"):
            raise ValueError(f"policy must be greedy or sample, got {self.policy!r}")
        # the model's matmuls in identification and refinement (train_ham: ham.yaml's own)
        self.matmul = resolve_matmul(self.declare_parameter("matmul", "auto").value)
        self.gen = torch.Generator().manual_seed(seed)
        self._lock = threading.Lock()  # one identification at a time
        self.pub = self.create_publisher(ObjectBelief, "ham/belief", 10)
        self.io = helper_node(self, "io")
        self.glance = GlanceClient(self.io)  # spun by the io thread
        self._server = ActionServer(self, IdentifyObject, "identify_object", self._on_identify,
                                    goal_callback=lambda _g: GoalResponse.ACCEPT,
                                    cancel_callback=lambda _h: CancelResponse.ACCEPT,
                                    callback_group=ReentrantCallbackGroup())
        self._train_lock = threading.Lock()  # one training at a time
        self._train_server = ActionServer(self, TrainHam, "train_ham", self._on_train,
                                          goal_callback=lambda _g: GoalResponse.ACCEPT,
                                          cancel_callback=lambda _h: CancelResponse.ACCEPT,
                                          callback_group=ReentrantCallbackGroup())
        self.place = self.io.create_client(PlaceObject, "sim/place_object")  # io thread
        self._refine_server = ActionServer(self, RefineHam, "refine_ham", self._on_refine,
                                           goal_callback=lambda _g: GoalResponse.ACCEPT,
                                           cancel_callback=lambda _h: CancelResponse.ACCEPT,
                                           callback_group=ReentrantCallbackGroup())
        have = self.models.available()
        self.get_logger().info(f"identify_object ready; models in {self.models.models_dir}: "
                               f"{', '.join(have) or 'none'}; policy {self.policy}; matmul "
                               f"{self.matmul.dtype} ({self.matmul.reason})")

    def model(self, glances: int) -> tuple[HAM, dict]:
        return self.models.get(glances)

    def run_glance(self, zone: str, x: float, phi: float) -> ExecuteGlance.Result:
        """A glance that touched, or GlanceFailed naming why not."""
        if not self.glance.wait_for_server(5.0):
            raise GlanceFailed("the execute_glance action is not available: is the glance "
                               "controller up?")
        try:
            res = self.glance.glance(zone, x, phi, self.glance_timeout)
        except GlanceError as exc:
            raise GlanceFailed(str(exc)) from None
        if not touched(res):
            raise GlanceFailed(f"glance x={x:+.2f} phi={phi:+.3f} failed: {res.message}")
        return res

    def _on_identify(self, goal_handle) -> IdentifyObject.Result:
        req, res = goal_handle.request, IdentifyObject.Result()
        t0 = time.monotonic()
        n = int(req.num_glances) or self.default_glances
        sure = float(req.confidence) if req.num_glances else self.default_confidence
        if not 0.0 <= sure <= 1.0:  # NaN fails too
            res.message = f"confidence must be in [0, 1] (0 = all glances), got {sure}"
            goal_handle.abort()
            return res

        def work() -> str:
            model, meta = self.model(n)
            names = [str(o) for o in meta.get("objects", [])]

            def on_glance(step: GlanceStep) -> None:
                self.pub.publish(ObjectBelief(
                    zone=req.zone, glances_done=step.done, glances_planned=step.planned,
                    class_names=names, probabilities=step.probabilities, next_x=step.next_x,
                    next_phi=step.next_phi))
                goal_handle.publish_feedback(IdentifyObject.Feedback(
                    glances_done=step.done, glances_planned=step.planned, x=step.x,
                    phi=step.phi, outcome=step.outcome, class_names=names,
                    probabilities=step.probabilities))

            ident = identify(model, names, lambda x, phi: self._glance_image(req.zone, x, phi), n,
                             sure=sure,
                             greedy=self.policy == "greedy", generator=self.gen,
                             matmul=self.matmul.dtype, on_glance=on_glance,
                             cancelled=lambda: goal_handle.is_cancel_requested)
            res.x, res.phi, res.outcomes = ident.x, ident.phi, ident.outcomes
            if ident.label:
                res.label, res.probabilities, res.class_names = (ident.label,
                                                                 ident.probabilities, names)
            res.message = ident.summary(n, sure)
            if ident.cancelled:
                return "canceled"
            res.success = True
            return "succeeded"

        serve_goal(goal_handle, res, self._lock, "busy: an identification is running", work,
                   (CheckpointError, GlanceFailed), self.get_logger(), f"identify {req.zone}")
        res.wall_time = time.monotonic() - t0
        return res

    def _on_train(self, goal_handle) -> TrainHam.Result:
        req, res = goal_handle.request, TrainHam.Result()

        def work() -> str:
            t0 = time.monotonic()
            n = int(req.glances)
            if not 1 <= n <= 10:
                raise ValueError(f"glances must be in 1..10, got {n}")
            cfg = load_config(req.config or None)
            tc = TrainConfig.from_config(cfg, glances=n, steps=int(req.steps) or None)
            ds_path = Path(req.dataset) if req.dataset else default_dataset_path()
            ds = load_dataset(ds_path)
            out_dir = Path(req.output_dir) if req.output_dir else self.train_dir
            out_dir.mkdir(parents=True, exist_ok=True)
            out = out_dir / model_name(n, False)
            self.get_logger().info(f"train_ham: {n} glances, {tc.steps} steps on {ds_path} "
                                   f"-> {out}")

            def on_step(step: int, stats: dict, running: float, ev: dict | None) -> None:
                if step % FEEDBACK_STEPS and not (ev and ev["step"] == step) \
                        and step != tc.steps:
                    return
                goal_handle.publish_feedback(TrainHam.Feedback(
                    step=step, steps=tc.steps, loss=float(stats["loss"]),
                    train_reward=float(running),
                    accuracy=float(ev["accuracy"]) if ev else 0.0))

            try:
                metrics = train(ds, HamConfig.from_config(cfg), tc, out, progress=False,
                                on_step=on_step, stop=lambda: goal_handle.is_cancel_requested)
            except TrainingInterrupted as exc:
                res.message = (f"cancelled at step {exc.step} of {tc.steps}; "
                               + (f"the state is in {exc.resume}: the same goal resumes from "
                                  "it" if exc.resume else "nothing to resume"))
                return "canceled"
            self.models.serve(n, out)  # what the file holds is what is served
            final = metrics["final"]
            res.success, res.checkpoint = True, str(out)
            res.accuracy_by_glance = [float(a) for a in final["accuracy_by_glance"]]
            res.train_seconds = float(metrics["train_seconds"])
            res.message = (f"trained {n} glances in {time.monotonic() - t0:.0f} s: accuracy "
                           f"{final['accuracy'] * 100:.1f} % offline; serving {out}")
            return "succeeded"

        return serve_goal(goal_handle, res, self._train_lock, "busy: a training is running",
                          work, (DatasetError, CheckpointError, ResumeError, ValueError, OSError),
                          self.get_logger(), "train_ham")

    # ------------------------------------------------------------------ refine_ham
    def _place(self, obj: str, zone: str, dx: float, dy: float, dyaw: float) -> None:
        fut = self.place.call_async(PlaceObject.Request(object=obj, zone=zone, dx=dx, dy=dy,
                                                        dyaw=dyaw))
        try:
            res = wait_future(fut, PLACE_TIMEOUT_S, "sim/place_object did not answer")
        except TimeoutError as exc:
            raise RefineError(str(exc)) from None
        if not res.success:
            raise RefineError(f"placing {obj} in {zone} failed: {res.message}")

    def _image(self, zone: str, x: float, phi: float) -> np.ndarray:
        return self._glance_image(zone, x, phi)[1]

    def _glance_image(self, zone: str, x: float, phi: float) -> tuple[int, np.ndarray]:
        """One glance's outcome and image (all-zero unless SUCCESS, as in the dataset)."""
        g = self.run_glance(zone, x, phi)
        image = msg_to_image(g.pressure) if g.outcome == R.SUCCESS else np.zeros((16, 16))
        return int(g.outcome), image

    def _on_refine(self, goal_handle) -> RefineHam.Result:
        """One refinement (ham_learning.refine.RefineSession) on this node's robot stack; the
        served model is the session's (RefinedCheckpoint)."""
        req, res = goal_handle.request, RefineHam.Result()

        def work() -> str:
            t0 = time.monotonic()
            n = int(req.glances)
            for name in ("eval_presentations", "validation_presentations"):
                if int(getattr(req, name)) > MAX_PRESENTATIONS:
                    raise RefineError(f"{name} must be <= {MAX_PRESENTATIONS} per object, "
                                      f"got {getattr(req, name)}")
            if not 1 <= n <= 10:  # before a model is loaded for it
                raise RefineError(f"glances must be in 1..10, got {n}")
            if not self.place.wait_for_service(timeout_sec=5.0):
                raise RefineError("refine_ham places the objects itself: no sim/place_object "
                                  "(simulation only)")
            base, meta = self.model(n)
            model, names = copy.deepcopy(base), [str(o) for o in meta["objects"]]
            cfg = RefineConfig(batch=int(req.batch) or RefineConfig.batch,
                               learning_rate=float(req.learning_rate) or RefineConfig.learning_rate)
            session = RefineSession(  # checks glances, budget and jitter (ValueError)
                model, len(names), n, int(req.budget), cfg, float(req.jitter_xy),
                float(req.jitter_yaw), int(req.seed), int(req.eval_presentations),
                int(req.validation_presentations), int(req.validate_every) or VALIDATE_UPDATES,
                CHECKPOINT_UPDATES, self.matmul.dtype)
            out_dir = Path(req.output_dir) if req.output_dir else self.train_dir
            out_dir.mkdir(parents=True, exist_ok=True)
            kept = RefinedCheckpoint(out_dir / model_name(n, False), meta, session, req.zone)

            def feedback(phase: str, accuracy: float = 0.0) -> None:
                r = session.result
                goal_handle.publish_feedback(RefineHam.Feedback(
                    phase=phase, episodes=r.episodes, glances_used=r.glances_used,
                    updates=session.refiner.updates, running_reward=session.running,
                    accuracy=accuracy))

            cancelled = lambda: goal_handle.is_cancel_requested  # noqa: E731
            runner = NodeRunner(self._place, self._image, self.matmul.dtype, req.zone, names,
                                cancelled)
            try:
                r = session.run(runner, kept.snapshot, feedback, cancelled)
            except RefineCancelled:
                self._refine_result(res, session.result, n, kept, True, 0.0)
                return "canceled"
            self._refine_result(res, r, n, kept, False, time.monotonic() - t0)
            return "succeeded"

        return serve_goal(goal_handle, res, self._train_lock,
                          "busy: a training or refinement is running", work,
                          (RefineError, GlanceFailed, CheckpointError, ValueError, OSError),
                          self.get_logger(), "refine_ham")

    def _refine_result(self, res: RefineHam.Result, r, n: int, kept: RefinedCheckpoint,
                       cancelled: bool, took: float) -> None:
        """The goal's result from the session's; a finished run's model is written and served."""
        res.accuracy_before = r.accuracy_before
        res.episodes, res.glances_used, res.updates = r.episodes, r.glances_used, r.updates
        res.train_accuracy, res.validation_glances = r.train_accuracy, r.validation_glances
        validation = bool(kept.session.validation)
        out = kept.path
        if cancelled:
            res.message = (f"cancelled after {r.episodes} episodes ({r.updates} updates)"
                           + (f"; {'best-validated' if validation else 'last'} checkpoint "
                              f"{out}" if kept.kept() else ""))
            return
        res.served_updates, res.accuracy_after = r.served_updates, r.accuracy_after
        if validation:
            res.validation_accuracy = r.validation_accuracy
        kept.finish(kept.session.model, r)
        self.models.serve(n, out)  # served as the file holds it
        res.success, res.checkpoint = True, str(out)
        chosen = (f"; validation ({len(kept.session.validation)} placements): the snapshot "
                  f"after {r.served_updates} updates, {r.validation_accuracy:.3f}"
                  if validation else "")
        res.message = (f"refined {n} glances with {r.glances_used} live glances "
                       f"({r.episodes} episodes, {r.updates} updates) in {took:.0f} s{chosen}: "
                       f"accuracy {res.accuracy_before:.3f} -> {res.accuracy_after:.3f}; "
                       f"serving {out}")


def main(args: list[str] | None = None) -> int:
    if not init("ham_agent", args):  # a missing or malformed params file
        return 2
    node = build(AgentNode, "ham_agent", args)  # a bad parameter, or an unknown one in a file
    if node is None:
        return 2
    spin_with_helper(node, node.io, "glances")
    return 0


if __name__ == "__main__":
    sys.exit(main())
