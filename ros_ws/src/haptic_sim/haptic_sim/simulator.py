"""HapticSimulator: owns the MuJoCo model/data of the haptic-glance world and steps it.

One physics step is one tick of the robot's 1 kHz joint-impedance loop, which runs inside
MuJoCo: affine actuators give K (q_cmd - q) - D qdot and actuator-routed gravity compensation
adds g(q) (see world._add_joint_impedance), so a whole control period is one
``mj_step(nstep=n)`` call. Between commands the robot holds the last target, as the KUKA does
when FRI packets stop.

Sensors (F/T, tactile) are evaluated only in the last step of each ``step(n)`` call: nobody can
read the ones in between, and the 48x48 tactile plate is most of the cost of a contact step.
Timing of readings: joint_state() and sensor_pose() are the current state; wrench() and
tactile_image() are sampled during the last step, i.e. one step (1 ms) old, like a sampled sensor.

Determinism: no wall-clock or global RNG is used; the only randomness is optional sensor noise
(``noise`` in world.yaml, off by default) from a generator seeded with ``seed``. Same config,
seed and command sequence give bit-identical data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .impedance import JointImpedance
from .noise import SensorNoise
from .tactile import TactileArray
from .world import WorldConfig, build_model

_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


class HapticSimulator:
    """KUKA LWR4 + F/T + Myrmex world with a joint-impedance inner loop."""

    def __init__(self, config: str | Path | WorldConfig | None = None, seed: int = 0) -> None:
        self.config = config if isinstance(config, WorldConfig) else WorldConfig.load(config)
        self.seed = int(seed)
        cfg = self.config
        self.model = build_model(cfg)
        self.data = mujoco.MjData(self.model)
        m = self.model

        self.joint_names = cfg.joint_names()
        jids = [m.joint(n).id for n in self.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self._act = np.array([m.actuator(n).id for n in cfg.actuator_names()])
        # Contiguous index ranges read as views (faster than fancy indexing at 1 kHz).
        self._q_sl = _as_slice(self._qadr)
        self._v_sl = _as_slice(self._dadr)
        self._a_sl = _as_slice(self._act)
        self.q_min = m.jnt_range[jids, 0].copy()
        self.q_max = m.jnt_range[jids, 1].copy()
        self.tau_max = m.jnt_actfrcrange[jids, 1].copy()

        robot = cfg.robot
        self.home = np.asarray(robot["home"], dtype=float)
        imp = cfg.impedance
        self._k0 = np.asarray(imp["stiffness"], dtype=float)
        self._d0 = np.asarray(imp["damping"], dtype=float)
        self.impedance = JointImpedance(self.q_min, self.q_max, self.tau_max, self._k0, self._d0,
                                        imp["max_stiffness"], imp["max_damping"], self.home)
        self.tactile = TactileArray.from_config(m, robot["tool_site"], cfg.tactile)
        self._tool_site = m.site(robot["tool_site"]).id
        self._ft_body = m.body(robot["ft_body"]).id
        self._f_adr = _sensor_slice(m, "ft_force")
        self._t_adr = _sensor_slice(m, "ft_torque")
        self._mocap = {name: int(m.body_mocapid[m.body(name).id]) for name in cfg.objects}
        noise = SensorNoise.from_dict(cfg.raw.get("noise"))
        self._noise_force = float(noise.force_std)
        self._noise_torque = float(noise.torque_std)
        self._noise_tactile = float(noise.tactile_std)
        # the sensor's own defects: fixed for this seed, whatever resets and readings follow
        self._taxel_gain = noise.taxel_map((self.tactile.rows, self.tactile.cols),
                                           np.random.default_rng([self.seed, 1]))
        self._placed: dict[str, tuple[str, float, float, float]] = {}  # zone -> (obj, dx, dy, dyaw)
        self._tau = np.zeros(len(jids))
        self.reset()

    # ------------------------------------------------------------------ state control
    def reset(self) -> None:
        """Robot to home at rest, default gains, time 0; object placements are kept."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._q_sl] = self.home
        self.impedance.set_command(self.home, self._k0, self._d0)
        self._apply_command()
        self._rng = np.random.default_rng(self.seed)
        self._tau[:] = 0.0
        self._apply_placements()
        mujoco.mj_forward(self.model, self.data)

    def set_command(self, q_target: Sequence[float] | np.ndarray,
                    stiffness: Sequence[float] | np.ndarray | None = None,
                    damping: Sequence[float] | np.ndarray | None = None) -> None:
        """New joint-impedance command (rad, N m/rad, N m s/rad); None keeps current gains.

        Raises ValueError with the reason (shape 7, finite, gains within limits) and keeps the
        previous command. Targets beyond the joint limits are clamped to them here (the node
        rejects such commands first: haptic_description.command_guard).
        """
        self.impedance.set_command(q_target, stiffness, damping)
        self._apply_command()

    def _apply_command(self) -> None:
        """Write the command into the native impedance actuators (gains are model fields)."""
        m, imp, a = self.model, self.impedance, self._act
        m.actuator_gainprm[a, 0] = imp.stiffness
        m.actuator_biasprm[a, 1] = -imp.stiffness
        m.actuator_biasprm[a, 2] = -imp.damping
        self.data.ctrl[self._a_sl] = np.clip(imp.q_cmd, self.q_min, self.q_max)

    def command(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The command in force: (q_target, stiffness, damping)."""
        imp = self.impedance
        return imp.q_cmd.copy(), imp.stiffness.copy(), imp.damping.copy()

    def step(self, n: int = 1) -> None:
        """Advance n physics steps, applying the impedance law at every step."""
        n = int(n)
        if n <= 0:
            return
        m, d = self.model, self.data
        if n > 1:
            m.opt.disableflags |= _SENSOR_OFF
            try:
                mujoco.mj_step(m, d, nstep=n - 1)
            finally:
                m.opt.disableflags &= ~_SENSOR_OFF
        mujoco.mj_step(m, d)
        self._tau[:] = d.qfrc_actuator[self._v_sl]

    # ------------------------------------------------------------------ readings
    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q rad, qdot rad/s, tau N m): tau is the joint torque (impedance law + gravity
        compensation) applied in the last step, what the KUKA reports as commanded torque."""
        d = self.data
        return d.qpos[self._q_sl].copy(), d.qvel[self._v_sl].copy(), self._tau.copy()

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """(force N, torque N m) in the F/T sensor frame (site ft_site).

        MuJoCo convention: the wrench the robot side exerts on the tool side. In free space with
        the pad facing down this is the tool weight along -z_sensor (the force's z is -m g);
        pressing on an object makes force z grow positive.
        """
        sd = self.data.sensordata
        f, t = sd[self._f_adr].copy(), sd[self._t_adr].copy()
        if self._noise_force:
            f += self._rng.normal(0.0, self._noise_force, 3)
        if self._noise_torque:
            t += self._rng.normal(0.0, self._noise_torque, 3)
        return f, t

    def tactile_image(self) -> np.ndarray:
        """Myrmex pressure image, float32 (16, 16) in [0, 1]; order in haptic_sim.tactile."""
        img = self.tactile.image(self.data.sensordata)
        if self._taxel_gain is not None:
            img = np.clip(img * self._taxel_gain, 0.0, 1.0).astype(np.float32)
        if self._noise_tactile:
            img = np.clip(img + self._rng.normal(0.0, self._noise_tactile, img.shape), 0.0, 1.0)
            img = img.astype(np.float32)
        return img

    def sensor_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Sensor frame (pad face centre, z out of the face) in world: (pos, quat wxyz)."""
        mujoco.mj_kinematics(self.model, self.data)
        pos = self.data.site_xpos[self._tool_site].copy()
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tool_site])
        return pos, quat

    def tool_weight(self) -> float:
        """Weight (N) the F/T sensor carries: everything in the subtree of its body."""
        g = float(np.linalg.norm(self.model.opt.gravity))
        return float(self.model.body_subtreemass[self._ft_body]) * g

    # ------------------------------------------------------------------ objects
    def place_object(self, name: str | None, zone: str, dx: float = 0.0, dy: float = 0.0,
                     dyaw: float = 0.0) -> None:
        """Put object ``name`` (None: nothing) in ``zone``, offset in the zone frame.

        An object already in another zone moves; an object already in this zone is parked.
        Raises ValueError (and changes nothing) for an unknown object/zone or a bad offset.
        """
        cfg = self.config
        if zone not in cfg.zones:
            raise ValueError(f"unknown zone {zone!r}; known: {sorted(cfg.zones)}")
        if name is not None and name not in cfg.objects:
            raise ValueError(f"unknown object {name!r}; known: {sorted(cfg.objects)}")
        try:
            off = [float(v) for v in (dx, dy, dyaw)]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"offsets must be numbers, got {(dx, dy, dyaw)!r}") from exc
        if not all(math.isfinite(v) for v in off):
            raise ValueError(f"offsets must be finite, got dx={dx}, dy={dy}, dyaw={dyaw}")
        hw = cfg.zones[zone].half_width
        if abs(off[0]) > hw or abs(off[1]) > hw or abs(off[2]) > math.pi:
            raise ValueError(f"offsets out of range: |dx|, |dy| <= {hw} m, |dyaw| <= pi")
        self._placed.pop(zone, None)
        if name is not None:
            for z, entry in list(self._placed.items()):
                if entry[0] == name:
                    del self._placed[z]
            self._placed[zone] = (name, off[0], off[1], off[2])
        self._apply_placements()
        mujoco.mj_forward(self.model, self.data)

    def placements(self) -> dict[str, dict[str, Any]]:
        """zone -> {object, dx, dy, dyaw} for every occupied zone."""
        return {z: {"object": o, "dx": dx, "dy": dy, "dyaw": dyaw}
                for z, (o, dx, dy, dyaw) in self._placed.items()}

    def _apply_placements(self) -> None:
        d, cfg = self.data, self.config
        for name, mid in self._mocap.items():
            d.mocap_pos[mid] = cfg.park_pose(name)
            d.mocap_quat[mid] = (1.0, 0.0, 0.0, 0.0)
        for zone_name, (name, dx, dy, dyaw) in self._placed.items():
            zone = cfg.zones[zone_name]
            mid = self._mocap[name]
            d.mocap_pos[mid] = zone.origin + zone.rotation() @ np.array([dx, dy, 0.0])
            half = 0.5 * (zone.yaw + dyaw)
            d.mocap_quat[mid] = (math.cos(half), 0.0, 0.0, math.sin(half))

    # ------------------------------------------------------------------ description
    def info(self) -> dict[str, Any]:
        """Static facts about the world, plus the current placements."""
        cfg, m = self.config, self.model
        return {
            "timestep": self.timestep,
            "seed": self.seed,
            "joint_names": list(self.joint_names),
            "joint_lower": self.q_min.tolist(),
            "joint_upper": self.q_max.tolist(),
            "torque_limits": self.tau_max.tolist(),
            "home": self.home.tolist(),
            "objects": {o.name: {"shape": o.shape, "width": o.width, "length": o.length,
                                 "height": o.height} for o in cfg.objects.values()},
            "zones": {z.name: {"origin": z.origin.tolist(), "yaw": z.yaw,
                               "half_width": z.half_width} for z in cfg.zones.values()},
            "placements": self.placements(),
            "tactile_shape": [self.tactile.rows, self.tactile.cols],
            "tactile_pitch": self.tactile.pitch,
            "tool_site": cfg.robot["tool_site"],
            "ft_site": cfg.robot["ft_site"],
            "tool_weight": self.tool_weight(),
            "nq": int(m.nq),
        }


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def _sensor_slice(model: mujoco.MjModel, name: str) -> slice:
    s = model.sensor(name)
    adr, dim = int(s.adr[0]), int(s.dim[0])
    return slice(adr, adr + dim)
