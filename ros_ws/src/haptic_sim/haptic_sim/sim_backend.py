"""The MuJoCo world as an arm backend (`haptic_drivers.arm_backend.ArmBackend`) of the one
arm-driver shell, plus what only a simulator offers.

Sim-only services live under `sim/` (`place_object`, `reset`, `info`) so nothing above depends
on them in normal operation. `/tf_static` (transient local) holds world -> `table` and world ->
`object/<name>` for every object where it is (placed, or parked out of the way), published
again, the full set, after each placement and reset: viewers draw the scene from it.

A cycle is `state_rate`'s period of physics (`steps_per_cycle` steps of the world's
timestep); the tactile image comes every `tactile_every` cycles. Free-running, the Pacer keeps
`real_time_factor` and sleeps in the shell's `wait`, so commands arriving meanwhile apply from
the next cycle; lockstep, the shell calls `cycle` once per step the lockstep rule grants.
Sensor readings are taken where the node took them (noise, when on, draws from the world's
seeded generator in the same order), so a lockstep run repeats bit for bit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, TransformStamped
from haptic_common.messages import pose_to_msg, stamp
from haptic_description.command_guard import CommandGuard
from haptic_description.kinematics import Kinematics
from haptic_drivers.arm_backend import ArmState, DriverShell
from haptic_msgs.srv import GetSimInfo, PlaceObject, ResetSim
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage

from .pacing import Pacer
from .simulator import HapticSimulator


class SimBackend:
    """HapticSimulator behind the ArmBackend protocol; `attach` adds `sim/` and /tf_static."""

    mode = "sim"
    clock = True
    carries_wrench = True
    carries_tactile = True

    def __init__(self, p: Mapping[str, object], logger: Any) -> None:
        self.sim = HapticSimulator(p["world_file"] or None, seed=int(p["seed"]))
        dt = self.sim.timestep
        self.state_rate, self.tactile_rate = float(p["state_rate"]), float(p["tactile_rate"])
        for name, rate in (("state_rate", self.state_rate), ("tactile_rate", self.tactile_rate)):
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"{name} must be > 0 and finite, got {rate}")
        self.steps_per_cycle = _ratio(1.0 / self.state_rate, dt, "state_rate period")
        tactile_steps = _ratio(1.0 / self.tactile_rate, dt, "tactile_rate period")
        self.tactile_every = _ratio(tactile_steps, self.steps_per_cycle, "tactile/state rates")
        self.lockstep = bool(p["lockstep"])
        self._sleep: Callable[[float], None] = time.sleep  # the shell's wait once attached
        self.pacer = Pacer(float(p["real_time_factor"]), sleep=lambda s: self._sleep(s))
        self.world_frame = str(p["world_frame"])
        self.description = str(self.sim.config.description_file())
        self.command_guard = CommandGuard.for_robot(Kinematics(self.sim.model),
                                                    self.sim.config.robot_config)
        self._cycles = 0
        self._logger = logger
        logger.info(
            f"world {self.description}: {len(self.sim.config.objects)} objects, zones "
            f"{sorted(self.sim.config.zones)}; dt {dt * 1e3:g} ms, state every "
            f"{self.steps_per_cycle} steps, tactile every {self.tactile_every} cycles, "
            f"rtf {self.pacer.rtf or 'max'}, lockstep {self.lockstep}"
        )

    # ------------------------------------------------------------------ ArmBackend
    def measured(self) -> np.ndarray:
        return self.sim.joint_state()[0]

    def apply(self, q: np.ndarray, stiffness: np.ndarray | None,
              damping: np.ndarray | None) -> None:
        self.sim.set_command(q, stiffness, damping)

    def hold(self) -> None:
        self.sim.set_command(self.sim.joint_state()[0])

    def cycle(self, timeout: float) -> ArmState:
        self.pacer.wait(self.sim.time)
        self.sim.step(self.steps_per_cycle)
        self._cycles += 1
        return self._read(with_tactile=self._cycles % self.tactile_every == 0)

    def state(self) -> ArmState:
        return self._read(with_tactile=True)

    def status(self) -> dict[str, str]:
        return {}

    def close(self) -> None:
        pass

    def _read(self, with_tactile: bool) -> ArmState:
        sim = self.sim
        q, qd, tau = sim.joint_state()
        force, torque = sim.wrench()
        image = sim.tactile_image() if with_tactile else None
        return ArmState(sim.time, q, qd, tau, force, torque, image)

    # ------------------------------------------------------------------ sim/ and /tf_static
    def attach(self, node: Any, shell: DriverShell) -> None:
        self._shell = shell
        self._logger = node.get_logger()
        if not self.lockstep:
            self._sleep = shell.wait
        self.pub_scene = node.create_publisher(
            TFMessage, "/tf_static", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                durability=DurabilityPolicy.TRANSIENT_LOCAL))
        node.create_service(PlaceObject, "sim/place_object", self._on_place)
        node.create_service(ResetSim, "sim/reset", self._on_reset)
        node.create_service(GetSimInfo, "sim/info", self._on_info)
        self.publish_scene()

    def _on_place(self, req: PlaceObject.Request, res: PlaceObject.Response):
        def place() -> str:
            self.sim.place_object(req.object or None, req.zone, req.dx, req.dy, req.dyaw)
            self.publish_scene()
            what = req.object or "nothing"
            return f"placed {what} in {req.zone} (dx={req.dx:g}, dy={req.dy:g}, dyaw={req.dyaw:g})"

        return self._answer(place, res)

    def _on_reset(self, req: ResetSim.Request, res: ResetSim.Response):
        def reset() -> str:
            if req.clear_objects:
                for zone in list(self.sim.placements()):
                    self.sim.place_object(None, zone)
            self.sim.reset()
            self._shell.restart(self.sim.time)
            self.publish_scene()
            return "reset to home" + (", objects cleared" if req.clear_objects else "")

        return self._answer(reset, res)

    def _answer(self, fn: Callable[[], str], res):
        try:
            res.message = self._shell.submit(fn, wait=True)
            res.success = True
        except ValueError as exc:
            res.success, res.message = False, str(exc)
        except TimeoutError:
            res.success, res.message = False, "simulator loop did not answer in time"
        if res.success:
            self._logger.info(res.message)
        else:
            self._logger.warning(res.message)
        return res

    def _on_info(self, _req: GetSimInfo.Request, res: GetSimInfo.Response):
        def info() -> GetSimInfo.Response:
            cfg, placed = self.sim.config, self.sim.placements()
            res.objects = sorted(cfg.objects)
            res.zones = sorted(cfg.zones)
            for name in res.zones:
                zone = cfg.zones[name]
                frame = PoseStamped()
                frame.header.frame_id = self.world_frame
                frame.pose = pose_to_msg(
                    zone.origin, (math.cos(zone.yaw / 2), 0.0, 0.0, math.sin(zone.yaw / 2)))
                res.zone_frames.append(frame)
                res.zone_half_widths.append(float(zone.half_width))
                res.placed.append(placed.get(name, {}).get("object", ""))
            res.joint_names = list(self.sim.joint_names)
            res.timestep = self.sim.timestep
            res.real_time_factor = self.pacer.rtf
            res.lockstep = self.lockstep
            res.description = self.description
            return res

        return self._shell.submit(info, wait=True)

    def publish_scene(self) -> None:
        """/tf_static: the table and every object body as they stand now (cycle thread)."""
        msg, ts = TFMessage(), stamp(self.sim.time)
        model, data = self.sim.model, self.sim.data
        for child, body in [("table", "table")] + [(f"object/{o}", o) for o in
                                                   sorted(self.sim.config.objects)]:
            b = model.body(body).id
            t = TransformStamped(child_frame_id=child)
            t.header.stamp, t.header.frame_id = ts, self.world_frame
            tr, rot = t.transform.translation, t.transform.rotation
            tr.x, tr.y, tr.z = data.xpos[b].tolist()
            rot.w, rot.x, rot.y, rot.z = data.xquat[b].tolist()
            msg.transforms.append(t)
        self.pub_scene.publish(msg)


def _ratio(a: float, b: float, what: str) -> int:
    """a / b as a positive integer, or a ValueError naming the parameters."""
    n = round(a / b)
    if n < 1 or abs(n * b - a) > 1e-6 * max(a, b):
        raise ValueError(f"{what}: {a:g} is not a positive integer multiple of {b:g}")
    return int(n)
