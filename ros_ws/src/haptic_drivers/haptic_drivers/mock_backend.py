"""The physics-free mock (MockRobot over the cached dataset) as an arm backend of the one
arm-driver shell (`arm_driver_node`), with the `sim/place_object` and `sim/info` services a
simulator offers, for the recorded objects, so graphs, CLIs and the collector run on it
unchanged.

`lockstep: true` advances one cycle per command the shell's lockstep rule grants (as fast as
the controllers allow, reproducible); `lockstep: false` runs at `state_rate` of wall time,
sleeping in the shell's `wait` so commands arriving meanwhile apply from the next cycle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from haptic_common.messages import pose_to_msg
from haptic_common.zones import ZoneConfig
from haptic_dataset.dataset import load_dataset
from haptic_dataset.paths import default_dataset_path
from haptic_description.command_guard import CommandGuard
from haptic_description.kinematics import Kinematics
from haptic_description.robot import default_robot
from haptic_msgs.srv import GetSimInfo, PlaceObject

from .arm_backend import ArmState, DriverShell
from .mock_robot import MockParams, MockRobot

MAX_LAG_S = 0.25  # s wall: a free-running mock further behind its schedule starts it anew


class MockBackend:
    """MockRobot behind the ArmBackend protocol."""

    mode = "mock"
    clock = True
    carries_wrench = True
    carries_tactile = True

    def __init__(self, p: Mapping[str, object], logger: Any,
                 clock: Callable[[], float] = time.monotonic) -> None:
        robot = default_robot()
        kin = Kinematics.from_description()
        self.command_guard = CommandGuard.for_robot(kin, robot)
        self.dataset_path = str(p["dataset_file"] or default_dataset_path())
        ds = load_dataset(self.dataset_path)
        zones = ZoneConfig.load(p["zones_file"] or None).zones
        params = MockParams(**{k: float(p[k]) for k in ("lag", "tool_weight", "event_force",
                                                        "contact_stiffness", "pad_half_extent")})
        self.robot = MockRobot(ds, zones, kin.fk_matrix, robot.home, params)
        self.state_rate = float(p["state_rate"])
        if not math.isfinite(self.state_rate) or self.state_rate <= 0:
            raise ValueError(f"state_rate must be > 0, got {self.state_rate}")
        self.tactile_rate = self.state_rate  # a pressure image with every state
        self.dt = 1.0 / self.state_rate
        self.lockstep = bool(p["lockstep"])
        self.world_frame = str(p["world_frame"])
        self._clock = clock
        self._due: float | None = None  # wall time of the next free-running cycle
        self._effort = np.zeros(len(self.robot.q))
        self._shell: DriverShell | None = None
        logger.info(f"mock driver on {self.dataset_path}: zone {self.robot.zone}, "
                    f"objects {list(self.robot.objects)}, lockstep {self.lockstep}")

    # ------------------------------------------------------------------ ArmBackend
    def measured(self) -> np.ndarray:
        return self.robot.q

    def apply(self, q: np.ndarray, stiffness: np.ndarray | None,
              damping: np.ndarray | None) -> None:
        self.robot.set_command(q)  # a kinematic arm: the gains change nothing

    def hold(self) -> None:
        self.robot.set_command(self.robot.q)

    def cycle(self, timeout: float) -> ArmState:
        if not self.lockstep:
            self._pace()
        self.robot.step(self.dt)
        return self.state()

    def state(self) -> ArmState:
        r = self.robot
        force, torque, image = r.sensors()
        return ArmState(r.time, r.q.copy(), r.qdot.copy(), self._effort, force, torque, image)

    def status(self) -> dict[str, str]:
        return {}

    def close(self) -> None:
        pass

    def _pace(self) -> None:
        """Wait for the next period of wall time (the shell's wait: commands keep coming)."""
        now = self._clock()
        if self._due is None or now - self._due > MAX_LAG_S:
            self._due = now
        elif self._due > now:
            wait = self._shell.wait if self._shell is not None else time.sleep
            wait(self._due - now)
        self._due += self.dt

    # ------------------------------------------------------------------ sim/ services
    def attach(self, node: Any, shell: DriverShell) -> None:
        self._shell = shell
        node.create_service(PlaceObject, "sim/place_object", self._on_place)
        node.create_service(GetSimInfo, "sim/info", self._on_sim_info)

    def _on_place(self, req: PlaceObject.Request, res: PlaceObject.Response):
        def place() -> str:
            if req.dx or req.dy or req.dyaw:
                raise ValueError("the mock driver replays the recorded placement only "
                                 "(dx = dy = dyaw = 0)")
            self.robot.place(req.object or None, req.zone)
            return f"placed {req.object or 'nothing'} in {req.zone}"

        try:
            res.message, res.success = self._shell.submit(place, wait=True), True
        except ValueError as exc:
            res.success, res.message = False, str(exc)
        except TimeoutError:
            res.success, res.message = False, "driver loop did not answer in time"
        return res

    def _on_sim_info(self, _req, res: GetSimInfo.Response):
        def info() -> GetSimInfo.Response:
            r = self.robot
            res.objects, res.zones = list(r.objects), [r.zone]
            zone = r.zones[r.zone]
            frame = PoseStamped()
            frame.header.frame_id = self.world_frame
            frame.pose = pose_to_msg(zone.origin, (math.cos(zone.yaw / 2), 0.0, 0.0,
                                                   math.sin(zone.yaw / 2)))
            res.zone_frames, res.zone_half_widths = [frame], [float(zone.half_width)]
            res.placed = [r.placed.get(r.zone, "")]
            res.joint_names = list(self.command_guard.joints)
            res.timestep, res.real_time_factor = self.dt, 0.0 if self.lockstep else 1.0
            res.lockstep = self.lockstep
            res.description = f"mock driver over {self.dataset_path}"
            return res

        return self._shell.submit(info, wait=True)
