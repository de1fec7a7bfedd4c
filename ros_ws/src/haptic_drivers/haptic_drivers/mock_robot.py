"""A physics-free robot that meets the driver contract (like ros2_control's mock hardware).

The arm is kinematic: the joints follow the accepted command through a first-order lag
(``q += (1 - exp(-dt / tau)) (q_cmd - q)``), inside the joint range the CommandGuard already
enforced. The sensors replay the cached dataset: where the pad is over a zone holding a "placed"
object, the pose is mapped to the nearest recorded glance (x, phi) of that object, and

- a recorded SUCCESS answers once the pad centre is at or below the height it had at that
  glance's event: the recorded pressure image, and a contact force of ``event_force`` growing
  with ``contact_stiffness`` below it;
- a recorded failure (HIGH_FORCE, DEVIATION, ...) gives no tactile signal (as recorded) and a
  contact force that grows with ``contact_stiffness`` once the pad's lowest corner reaches the
  object's top (its highest recorded event) - the glance then ends HIGH_FORCE at the stack's
  force stop, and the learner sees what the dataset holds: the pose and an empty image.

So the unchanged controllers, glance controller and agent run identifications on it at the
speed of the Python nodes alone. The F/T reading is the force of the robot side on the tool
side (the contract's sign): the tool weight held up, less the contact force pushing it up,
expressed in the sensor frame (the F/T frame's axes are the pad's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from haptic_common.zones import PHI_LIMIT, Zone

SUCCESS = 0


@dataclass(frozen=True)
class MockParams:
    lag: float = 0.02  # s: joint time constant (a stiff, well-damped arm)
    tool_weight: float = 3.8  # N: F/T sensor to pad, as the sim's tool weighs
    event_force: float = 2.0  # N: contact force at a recorded event (the sim's are 1.5-3 N)
    contact_stiffness: float = 500.0  # N/m: force growth below the contact height
    pad_half_extent: float = 0.048  # m: housing half-width (tilted: its corner reaches lower)

    def __post_init__(self) -> None:
        for name in ("lag", "tool_weight", "event_force", "contact_stiffness",
                     "pad_half_extent"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"{name} must be > 0 and finite, got {v}")


class MockRobot:
    """Joint state, F/T and tactile of a kinematic arm over the cached dataset."""

    def __init__(self, dataset, zones: dict[str, Zone], fk_matrix, home: np.ndarray,
                 params: MockParams | None = None) -> None:
        self.ds, self.zones, self.fk = dataset, dict(zones), fk_matrix
        self.params = params or MockParams()
        self.zone = str(dataset.metadata.get("zone", ""))
        if self.zone not in self.zones:
            raise ValueError(f"the dataset was recorded in zone {self.zone!r}, which the zones "
                             f"file does not have ({sorted(self.zones)})")
        self.objects = tuple(dataset.objects)
        self.x = np.asarray(dataset.x, dtype=float)
        self.phi = np.asarray(dataset.phi, dtype=float)
        top = self.zones[self.zone].origin[2]
        self._event_h = dataset.sensor_pose[..., 2] - top  # (O, X, P) pad height at the event
        ok = dataset.outcome == SUCCESS
        self._top = np.array([self._event_h[o][ok[o]].max() if ok[o].any() else 0.06
                              for o in range(len(self.objects))])  # object top (flat glances)
        self.home = np.asarray(home, dtype=float)
        self.reset()

    def reset(self) -> None:
        self.q = self.home.copy()
        self.qdot = np.zeros_like(self.q)
        self.q_cmd = self.home.copy()
        self.time = 0.0
        self.placed: dict[str, str] = {}

    def place(self, obj: str | None, zone: str) -> None:
        """Put a recorded object into the dataset's zone (None: empty it)."""
        if zone != self.zone:
            raise ValueError(f"the mock driver replays zone {self.zone!r} only, not {zone!r}")
        if obj and obj not in self.objects:
            raise ValueError(f"unknown object {obj!r}; recorded: {list(self.objects)}")
        if obj:
            self.placed[zone] = obj
        else:
            self.placed.pop(zone, None)

    def set_command(self, q: np.ndarray) -> None:
        self.q_cmd = np.asarray(q, dtype=float).copy()

    def step(self, dt: float) -> None:
        a = 1.0 - math.exp(-dt / self.params.lag)
        q = self.q + a * (self.q_cmd - self.q)
        self.qdot = (q - self.q) / dt
        self.q, self.time = q, self.time + dt

    # ------------------------------------------------------------------ sensors
    def glance_pose(self) -> tuple[float, float, float, np.ndarray]:
        """(x, phi, height above the zone, sensor rotation) of the pad over the zone."""
        pose = self.fk(self.q)
        zone = self.zones[self.zone]
        rz = zone.rotation()
        local = rz.T @ (pose[:3, 3] - zone.origin)
        m = rz.T @ pose[:3, :3]  # = Ry(phi + pi) for a glance pose
        phi = math.atan2(m[0, 2], m[0, 0]) - math.pi
        phi = (phi + math.pi) % (2 * math.pi) - math.pi
        return float(local[0] / zone.half_width), phi, float(local[2]), pose[:3, :3]

    def _entry(self, x: float, phi: float) -> tuple[int, int] | None:
        """Nearest recorded (ix, iphi) if (x, phi) lies on the grid (half a step around it)."""
        ix, ip = int(np.abs(self.x - x).argmin()), int(np.abs(self.phi - phi).argmin())
        dx = (self.x[1] - self.x[0]) / 2 if len(self.x) > 1 else 0.05
        dp = (self.phi[1] - self.phi[0]) / 2 if len(self.phi) > 1 else 0.02
        if abs(self.x[ix] - x) > dx + 1e-9 or abs(self.phi[ip] - phi) > dp + 1e-9 \
                or abs(phi) > PHI_LIMIT + dp:
            return None
        return ix, ip

    def sensors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(force (3,) N, torque (3,) N m, pressure image (16, 16)) in the sensor frame."""
        p = self.params
        image = np.zeros(self.ds.pressure.shape[-2:], dtype=np.float32)
        x, phi, h, rot = self.glance_pose()
        contact = 0.0
        obj = self.placed.get(self.zone)
        entry = self._entry(x, phi) if obj is not None else None
        if entry is not None:
            o = self.objects.index(obj)
            ix, ip = entry
            if self.ds.outcome[o, ix, ip] == SUCCESS:
                h_e = self._event_h[o, ix, ip]
                if h <= h_e:
                    image = self.ds.pressure[o, ix, ip].astype(np.float32)
                    contact = p.event_force + p.contact_stiffness * (h_e - h)
            else:
                h_fail = self._top[o] + p.pad_half_extent * abs(math.sin(phi))
                contact = max(0.0, p.contact_stiffness * (h_fail - h))
        world = np.array([0.0, 0.0, p.tool_weight - contact])
        return rot.T @ world, np.zeros(3), image
