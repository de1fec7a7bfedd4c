"""`ham_agent`: identifies the object in a zone online with a trained HAM.

The `identify_object` action (haptic_msgs/action/IdentifyObject, goal: zone, num_glances,
confidence) loads the model trained for that many glances (shipped in ham_agent/models, or
`models_dir`)
and runs the HAM's episode step API (`begin`, `next_pose`, `step`: the same calls training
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

import sys
import threading
import time
import traceback
from pathlib import Path

import numpy as np
import torch
from ham_learning.arithmetic import inference_context, resolve_matmul
from ham_learning.checkpoint import CheckpointError, load_checkpoint
from ham_learning.model import HAM, HamConfig
from ham_learning.paths import default_models_dir, model_name
from ham_learning.refine import (
    EpisodeRecord,
    Placement,
    RefineCancelled,
    RefineConfig,
    RefinedCheckpoint,
    RefineSession,
    greedy_answer,
    policy_episode,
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
)
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.dataset import DatasetError, load_dataset
from haptic_dataset.lookup import normalise_pressure
from haptic_dataset.paths import default_dataset_path
from haptic_msgs.action import ExecuteGlance, IdentifyObject, RefineHam, TrainHam
from haptic_msgs.msg import ObjectBelief
from haptic_msgs.srv import PlaceObject
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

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
        self.models_dir = Path(models) if models else default_models_dir()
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
        self._models: dict[int, tuple[HAM, dict]] = {}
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
        have = sorted(p.name for p in self.models_dir.glob("ham_g*.pt"))
        self.get_logger().info(f"identify_object ready; models in {self.models_dir}: "
                               f"{', '.join(have) or 'none'}; policy {self.policy}; matmul "
                               f"{self.matmul.dtype} ({self.matmul.reason})")

    def model(self, glances: int) -> tuple[HAM, dict]:
        """The model trained for `glances` glances; CheckpointError naming the file if it is
        missing, damaged, or not a model that names its classes for that many glances."""
        if glances not in self._models:
            path = self.models_dir / model_name(glances, False)
            model, meta = load_checkpoint(path)
            if "objects" not in meta:
                raise CheckpointError(f"{path}: meta lacks 'objects' (the class names)")
            if meta.get("glances", glances) != glances:
                raise CheckpointError(f"{path}: trained for {meta['glances']} glances, not "
                                      f"{glances}")
            self._models[glances] = model, meta
        return self._models[glances]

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

    @torch.inference_mode()
    def _on_identify(self, goal_handle) -> IdentifyObject.Result:
        req, res = goal_handle.request, IdentifyObject.Result()
        t0 = time.monotonic()
        n = int(req.num_glances) or self.default_glances
        sure = float(req.confidence) if req.num_glances else self.default_confidence
        if not 0.0 <= sure <= 1.0:  # NaN fails too
            res.message = f"confidence must be in [0, 1] (0 = all glances), got {sure}"
            goal_handle.abort()
            return res
        if not self._lock.acquire(blocking=False):
            res.message = "busy: an identification is running"
            goal_handle.abort()
            return res
        cancelled = False
        try:
            model, meta = self.model(n)
            names = [str(o) for o in meta.get("objects", [])]
            state = model.begin(1)
            probs = None
            for k in range(n):
                if goal_handle.is_cancel_requested:
                    cancelled = True
                    break
                pose, _, _ = model.next_pose(state, greedy=self.policy == "greedy",
                                             generator=self.gen)
                x, phi = float(pose[0, 0]), float(pose[0, 1]) * PHI_LIMIT
                g = self.run_glance(req.zone, x, phi)
                img = msg_to_image(g.pressure) if g.outcome == R.SUCCESS else np.zeros((16, 16))
                p = normalise_pressure(torch.as_tensor(img, dtype=torch.float32).reshape(1, -1))
                with inference_context(self.matmul.dtype):
                    state = model.step(state, p, pose)
                probs = state.log_probs.exp()[0]
                res.x.append(x)
                res.phi.append(phi)
                res.outcomes.append(int(g.outcome))
                self._publish_belief(model, state, req.zone, k + 1, n, names, probs, goal_handle,
                                     x, phi, int(g.outcome))
                if sure > 0.0 and float(probs.max()) >= sure:
                    break
            if probs is not None:
                best = int(torch.argmax(probs))
                res.label = names[best]
                res.probabilities, res.class_names = probs.tolist(), names
            if cancelled:
                res.message = (f"cancelled after {len(res.x)} of {n} glances"
                               + (f"; belief so far: {res.label}" if probs is not None else ""))
            else:
                res.success = True
                early = f" of {n} (sure: p >= {sure:g})" if len(res.x) < n else ""
                res.message = (f"{res.label} (p = {max(res.probabilities):.3f}) "
                               f"after {len(res.x)}{early} glances")
        except (CheckpointError, GlanceFailed) as exc:
            res.success, res.message = False, str(exc)
            self.get_logger().error(res.message)
        except Exception as exc:  # a bug must still answer the goal with what went wrong
            res.success, res.message = False, f"internal error: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"{res.message}\n{traceback.format_exc()}")
        finally:
            self._lock.release()
        res.wall_time = time.monotonic() - t0
        if cancelled:
            goal_handle.canceled()
        elif res.success:
            self.get_logger().info(f"{req.zone}: {res.message} ({res.wall_time:.1f} s)")
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return res

    def _on_train(self, goal_handle) -> TrainHam.Result:
        req, res = goal_handle.request, TrainHam.Result()
        if not self._train_lock.acquire(blocking=False):
            res.message = "busy: a training is running"
            goal_handle.abort()
            return res
        t0 = time.monotonic()
        try:
            n = int(req.glances)
            if not 1 <= n <= 10:
                raise ValueError(f"glances must be in 1..10, got {n}")
            cfg = load_config(req.config or None)
            tc = TrainConfig.from_config(cfg, glances=n, steps=int(req.steps) or None)
            model_cfg = HamConfig.from_config(cfg)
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

            metrics = train(ds, model_cfg, tc, out, progress=False, on_step=on_step,
                            stop=lambda: goal_handle.is_cancel_requested)
            model, meta = load_checkpoint(out)  # what the file holds is what is served
            self._models[n] = model, meta
            final = metrics["final"]
            res.success, res.checkpoint = True, str(out)
            res.accuracy_by_glance = [float(a) for a in final["accuracy_by_glance"]]
            res.train_seconds = float(metrics["train_seconds"])
            res.message = (f"trained {n} glances in {time.monotonic() - t0:.0f} s: accuracy "
                           f"{final['accuracy'] * 100:.1f} % offline; serving {out}")
        except TrainingInterrupted as exc:
            res.message = (f"cancelled at step {exc.step} of {tc.steps}; "
                           + (f"the state is in {exc.resume}: the same goal resumes from it"
                              if exc.resume else "nothing to resume"))
            goal_handle.canceled()
            return res
        except (DatasetError, CheckpointError, ResumeError, ValueError, OSError) as exc:
            res.message = str(exc)
            self.get_logger().error(f"train_ham: {res.message}")
        except Exception as exc:  # a bug must still answer the goal with what went wrong
            res.message = f"internal error: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"train_ham: {res.message}\n{traceback.format_exc()}")
        finally:
            self._train_lock.release()
        if res.success:
            self.get_logger().info(f"train_ham: {res.message}")
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return res

    # ------------------------------------------------------------------ refine_ham
    def _place(self, obj: str, zone: str, dx: float, dy: float, dyaw: float) -> None:
        fut = self.place.call_async(PlaceObject.Request(object=obj, zone=zone, dx=dx, dy=dy,
                                                        dyaw=dyaw))
        if not _wait(fut, PLACE_TIMEOUT_S):
            raise RefineError(f"sim/place_object did not answer in {PLACE_TIMEOUT_S:g} s")
        res = fut.result()
        if not res.success:
            raise RefineError(f"placing {obj} in {zone} failed: {res.message}")

    def _image(self, zone: str, x: float, phi: float) -> np.ndarray:
        g = self.run_glance(zone, x, phi)
        return msg_to_image(g.pressure) if g.outcome == R.SUCCESS else np.zeros((16, 16))

    def _on_refine(self, goal_handle) -> RefineHam.Result:
        """One refinement (ham_learning.refine.RefineSession) on this node's robot stack; the
        served model is the session's (RefinedCheckpoint)."""
        import copy

        req, res = goal_handle.request, RefineHam.Result()
        if not self._train_lock.acquire(blocking=False):
            res.message = "busy: a training or refinement is running"
            goal_handle.abort()
            return res
        t0 = time.monotonic()
        cancelled = False
        try:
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

            runner = _NodeRunner(self, req.zone, names, lambda: goal_handle.is_cancel_requested)
            try:
                r = session.run(runner, kept.snapshot, feedback,
                                lambda: goal_handle.is_cancel_requested)
            except RefineCancelled:
                cancelled, r = True, session.result
            self._refine_result(res, r, n, kept, cancelled, time.monotonic() - t0)
        except (RefineError, GlanceFailed, CheckpointError, ValueError, OSError) as exc:
            res.message = str(exc)
            self.get_logger().error(f"refine_ham: {res.message}")
        except Exception as exc:  # a bug must still answer the goal with what went wrong
            res.message = f"internal error: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"refine_ham: {res.message}\n{traceback.format_exc()}")
        finally:
            self._train_lock.release()
        if cancelled:
            goal_handle.canceled()
        elif res.success:
            self.get_logger().info(f"refine_ham: {res.message}")
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return res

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
        self._models[n] = load_checkpoint(out)  # served as the file holds it
        res.success, res.checkpoint = True, str(out)
        chosen = (f"; validation ({len(kept.session.validation)} placements): the snapshot "
                  f"after {r.served_updates} updates, {r.validation_accuracy:.3f}"
                  if validation else "")
        res.message = (f"refined {n} glances with {r.glances_used} live glances "
                       f"({r.episodes} episodes, {r.updates} updates) in {took:.0f} s{chosen}: "
                       f"accuracy {res.accuracy_before:.3f} -> {res.accuracy_after:.3f}; "
                       f"serving {out}")

    def _publish_belief(self, model: HAM, state, zone: str, done: int, planned: int,
                        names: list[str], probs: torch.Tensor, goal_handle, x: float, phi: float,
                        outcome: int) -> None:
        nxt, _ = model.propose(state.h, greedy=True)
        self.pub.publish(ObjectBelief(
            zone=zone, glances_done=done, glances_planned=planned, class_names=names,
            probabilities=probs.tolist(), next_x=float(nxt[0, 0]),
            next_phi=float(nxt[0, 1]) * PHI_LIMIT))
        goal_handle.publish_feedback(IdentifyObject.Feedback(
            glances_done=done, glances_planned=planned, x=x, phi=phi, outcome=outcome,
            class_names=names, probabilities=probs.tolist()))


class _NodeRunner:
    """refine_ham's episodes on the node's own robot stack, one after another (a cancel
    stops after the current episode)."""

    def __init__(self, node: AgentNode, zone: str, names: list[str], cancelled) -> None:
        self.node, self.zone, self.names, self.cancelled = node, zone, names, cancelled

    def _glance(self, x: float, phi: float) -> np.ndarray:
        return self.node._image(self.zone, x, phi)

    def _place(self, p: Placement) -> None:
        self.node._place(self.names[p.obj], self.zone, p.dx, p.dy, p.dyaw)

    def episodes(self, model: HAM, jobs, done) -> list[EpisodeRecord]:
        out = []
        for job in jobs:
            if out and self.cancelled():
                raise RefineCancelled(len(out))
            self._place(job.placement)
            out.append(policy_episode(model, self._glance, job.noise, self.node.matmul.dtype))
            done(len(out) - 1)
        return out

    def answers(self, model: HAM, placements, glances: int, done) -> list[int]:
        out = []
        for p in placements:
            self._place(p)
            out.append(greedy_answer(model, self._glance, glances, self.node.matmul.dtype))
            done(len(out) - 1, out[-1])
        return out


def _wait(future, timeout: float) -> bool:
    """Block until `future` (completed by the io thread) is done; False after `timeout` s."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(timeout)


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
