"""`ham_agent`: identifies the object in a zone online with a trained HAM.

`identify_object(zone, num_glances)` loads the model trained for that many glances (shipped
in ham_agent/models, or `models_dir`), and for each glance asks its location net for a pose,
runs it with `execute_glance`, folds the pressure image (all-zero for a failed glance, as in
the dataset) into the LSTM and publishes the belief on `ham/belief`; after the last glance
it answers with the most probable object.

Threads: the execute_glance client lives on a helper node spun by its own executor, so the
service handler can wait for glances without starving anything (see glance_node.py).
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
import torch
from haptic_msgs.msg import ObjectBelief
from haptic_msgs.srv import ExecuteGlance, IdentifyObject
from haptic_sim.messages import msg_to_image
from haptic_sim.spinning import spin_with_helper
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from .checkpoint import CheckpointError, load_checkpoint
from .lookup import PHI_SCALE, normalise_pressure
from .model import HAM
from .paths import default_models_dir
from .train import model_name

R = ExecuteGlance.Response


class GlanceFailed(RuntimeError):
    """execute_glance did not answer, or answered INVALID/BUSY/ERROR."""


class AgentNode(Node):
    def __init__(self) -> None:
        super().__init__("ham_agent")
        models = self.declare_parameter("models_dir", "").value
        self.models_dir = Path(models) if models else default_models_dir()
        self.default_glances = int(self.declare_parameter("default_glances", 8).value)
        self.policy = self.declare_parameter("policy", "greedy").value
        self.glance_timeout = float(self.declare_parameter("glance_timeout", 60.0).value)
        seed = int(self.declare_parameter("seed", 0).value)
        if self.policy not in ("greedy", "sample"):
            raise ValueError(f"policy must be greedy or sample, got {self.policy!r}")
        self.gen = torch.Generator().manual_seed(seed)
        self._models: dict[int, tuple[HAM, dict]] = {}
        self._lock = threading.Lock()  # one identification at a time
        self.pub = self.create_publisher(ObjectBelief, "ham/belief", 10)
        self.io = Node(f"{self.get_name()}_io", context=self.context,
                       use_global_arguments=False)
        self.glance = self.io.create_client(ExecuteGlance, "execute_glance")
        self.create_service(IdentifyObject, "identify_object", self._on_identify,
                            callback_group=ReentrantCallbackGroup())
        have = sorted(p.name for p in self.models_dir.glob("ham_g*.pt"))
        self.get_logger().info(f"identify_object ready; models in {self.models_dir}: "
                               f"{', '.join(have) or 'none'}; policy {self.policy}")

    def model(self, glances: int) -> tuple[HAM, dict]:
        if glances not in self._models:
            self._models[glances] = load_checkpoint(self.models_dir / model_name(glances, False))
        return self._models[glances]

    def run_glance(self, zone: str, x: float, phi: float) -> ExecuteGlance.Response:
        if not self.glance.wait_for_service(timeout_sec=5.0):
            raise GlanceFailed("execute_glance is not available: is the glance controller up?")
        done = threading.Event()
        fut = self.glance.call_async(ExecuteGlance.Request(zone=zone, x=x, phi=phi))
        fut.add_done_callback(lambda _f: done.set())
        if not done.wait(self.glance_timeout):
            self.glance.remove_pending_request(fut)
            raise GlanceFailed(f"no answer from execute_glance in {self.glance_timeout:g} s")
        res = fut.result()
        if res.outcome in (R.INVALID, R.BUSY, R.ERROR):
            raise GlanceFailed(f"glance x={x:+.2f} phi={phi:+.3f} failed: {res.message}")
        return res

    @torch.inference_mode()
    def _on_identify(self, req: IdentifyObject.Request,
                     res: IdentifyObject.Response) -> IdentifyObject.Response:
        t0 = time.monotonic()
        n = int(req.num_glances) or self.default_glances
        if not self._lock.acquire(blocking=False):
            res.message = "busy: an identification is running"
            return res
        try:
            model, meta = self.model(n)
            names = [str(o) for o in meta.get("objects", [])]
            h, c = model.initial_state(1)
            for k in range(n):
                pose, _ = model.propose(h, greedy=self.policy == "greedy", generator=self.gen)
                x, phi = float(pose[0, 0]), float(pose[0, 1]) * PHI_SCALE
                g = self.run_glance(req.zone, x, phi)
                img = msg_to_image(g.pressure) if g.outcome == R.SUCCESS else np.zeros((16, 16))
                p = normalise_pressure(torch.as_tensor(img, dtype=torch.float32).reshape(1, -1))
                h, c = model.observe(p, pose, (h, c))
                probs = model.classify(h).exp()[0]
                res.x.append(x)
                res.phi.append(phi)
                res.outcomes.append(int(g.outcome))
                nxt, _ = model.propose(h, greedy=True)
                self.pub.publish(ObjectBelief(
                    zone=req.zone, glances_done=k + 1, glances_planned=n, class_names=names,
                    probabilities=probs.tolist(), next_x=float(nxt[0, 0]),
                    next_phi=float(nxt[0, 1]) * PHI_SCALE))
            best = int(torch.argmax(probs))
            res.success, res.label = True, names[best]
            res.probabilities, res.class_names = probs.tolist(), names
            res.message = f"{names[best]} (p = {float(probs[best]):.3f}) after {n} glances"
        except (CheckpointError, GlanceFailed) as exc:
            res.success, res.message = False, str(exc)
            self.get_logger().error(res.message)
        finally:
            self._lock.release()
        res.wall_time = time.monotonic() - t0
        if res.success:
            self.get_logger().info(f"{req.zone}: {res.message} ({res.wall_time:.1f} s)")
        return res


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    try:
        node = AgentNode()
    except ValueError as exc:
        print(f"ham_agent: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    spin_with_helper(node, node.io, "glances")
    return 0


if __name__ == "__main__":
    sys.exit(main())
