"""Build the haptic-glance MuJoCo world from the robot MJCF and ``world.yaml``.

The MJCF (haptic_description) holds the robot (arm, F/T sensor, Myrmex pad) and robot.yaml its
joints and gains; haptic_common's zones.yaml the exploration zones. This module adds what only
the simulation needs: physics options, floor, table, the zones' sites, the four objects (static
mocap bodies, parked below the floor until placed) and the Myrmex tactile sensor (MuJoCo's
built-in ``tactile`` sensor on a supersampled ``plate`` mesh). Keeping the world in YAML lets
experiments change zones and objects without touching code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import yaml
from haptic_common.zones import Zone, ZoneConfig
from haptic_description.robot import RobotConfig

from . import paths

TACTILE_SENSOR = "myrmex_tactile"
TACTILE_GEOM = "myrmex_taxels"
TACTILE_MESH = "myrmex_plate"
WORLD_CONTYPE = 2  # world/object geoms touch robot geoms (contype 1), never each other
WORLD_CONAFFINITY = 1


@dataclass(frozen=True)
class ObjectSpec:
    """One explorable object; its frame is its bottom centre, width along zone x."""

    name: str
    shape: str  # box | prism | half_cylinder | house
    width: float
    length: float
    height: float
    rgba: tuple[float, float, float, float]
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class WorldConfig:
    """Parsed ``world.yaml`` + the robot and zones it names; ``raw`` keeps every world section."""

    path: Path
    raw: dict[str, Any]
    zones: dict[str, Zone]
    objects: dict[str, ObjectSpec]
    robot_config: RobotConfig
    zone_config: ZoneConfig

    @classmethod
    def load(cls, path: str | Path | None = None) -> WorldConfig:
        """Read and check a world file (default: the package's ``config/world.yaml``); its
        ``robot_file`` / ``zones_file`` (empty: the installed ones) name the robot and zones."""
        path = Path(path) if path is not None else paths.config_path()
        with open(path, encoding="utf-8") as f:
            raw = yaml.safe_load(f)
        robot = RobotConfig.load(raw.get("robot_file") or None)
        zone_cfg = ZoneConfig.load(raw.get("zones_file") or None)
        zones = dict(zone_cfg.zones)
        objects = {}
        for name, o in raw["objects"].items():
            extra = {k: v for k, v in o.items()
                     if k not in ("shape", "width", "length", "height", "rgba")}
            objects[name] = ObjectSpec(name, str(o["shape"]), float(o["width"]),
                                       float(o["length"]), float(o["height"]),
                                       tuple(float(c) for c in o["rgba"]), extra)
        if not zones or not objects:
            raise ValueError(f"{path}: needs at least one zone and one object")
        return cls(path, raw, zones, objects, robot, zone_cfg)

    @property
    def robot(self) -> dict[str, Any]:
        return self.robot_config.robot

    @property
    def tactile(self) -> dict[str, Any]:
        return self.raw["tactile"]

    @property
    def impedance(self) -> dict[str, list[float]]:
        return self.robot_config.impedance.as_dict()

    @property
    def table_top(self) -> float:
        return self.zone_config.table_top_height

    def joint_names(self) -> list[str]:
        return list(self.robot_config.joints)

    def actuator_names(self) -> list[str]:
        return [str(a) for a in self.robot["actuators"]]

    def description_file(self) -> Path:
        return self.robot_config.description_file()

    def park_pose(self, name: str) -> np.ndarray:
        """Where an unplaced object waits: below the floor, spread out along x."""
        i = list(self.objects).index(name)
        return np.array([i * float(self.raw["park_spacing"]), 0.0, float(self.raw["park_z"])])


# --------------------------------------------------------------------------- object meshes
def object_vertices(obj: ObjectSpec) -> np.ndarray:
    """Vertices (N, 3) of a convex object in its frame (bottom centre); MuJoCo takes the hull.

    All four shapes are convex, so hull collision is exact and the tactile SDF matches.
    """
    hw, hl, h = obj.width / 2, obj.length / 2, obj.height
    radius = float(obj.params.get("ridge_radius", 0.0))
    if obj.shape == "prism":
        prof = [(-hw, 0.0), (hw, 0.0), *_fillet((hw, 0.0), (0.0, h), (-hw, 0.0), radius)]
    elif obj.shape == "house":
        wall = float(obj.params["wall_height"])
        prof = [(-hw, 0.0), (hw, 0.0), (hw, wall),
                *_fillet((hw, wall), (0.0, h), (-hw, wall), radius), (-hw, wall)]
    elif obj.shape == "half_cylinder":
        n = int(obj.params.get("segments", 48))
        ang = np.linspace(0.0, np.pi, n + 1)
        prof = [(hw * np.cos(a), h * np.sin(a)) for a in ang]
    else:
        raise ValueError(f"object {obj.name!r}: no mesh for shape {obj.shape!r}")
    verts = [(x, y, z) for (x, z) in prof for y in (-hl, hl)]
    return np.asarray(verts, dtype=float)


def _fillet(a: tuple[float, float], apex: tuple[float, float], b: tuple[float, float],
            radius: float, n: int = 8) -> list[tuple[float, float]]:
    """Replace the profile corner ``apex`` (between neighbours a, b) by a circular arc.

    A perfectly sharp 90 deg ridge touches the pad on a line thinner than the tactile sampling
    pitch, so its image would depend on where the ridge falls between sample points; real
    objects have rounded edges, and a 2-3 mm radius makes ridge glances trigger at a few N.
    """
    if radius <= 0.0:
        return [apex]
    p = np.asarray(apex, dtype=float)
    u = (np.asarray(a) - p) / np.linalg.norm(np.asarray(a) - p)
    v = (np.asarray(b) - p) / np.linalg.norm(np.asarray(b) - p)
    half = 0.5 * np.arccos(np.clip(u @ v, -1.0, 1.0))
    bis = (u + v) / np.linalg.norm(u + v)
    centre = p + bis * radius / np.sin(half)
    t_a = p + u * radius / np.tan(half)
    t_b = p + v * radius / np.tan(half)
    ang_a = np.arctan2(*(t_a - centre)[::-1])
    ang_b = np.arctan2(*(t_b - centre)[::-1])
    angles = np.linspace(ang_a, ang_b, n + 1)
    return [(float(centre[0] + radius * np.cos(t)), float(centre[1] + radius * np.sin(t)))
            for t in angles]


# --------------------------------------------------------------------------- model building
def _add_options(spec: mujoco.MjSpec, phys: dict[str, Any]) -> None:
    opt = spec.option
    opt.timestep = float(phys["timestep"])
    opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{phys['integrator'].upper()}")
    opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{phys['cone'].upper()}")
    opt.impratio = float(phys["impratio"])
    opt.noslip_iterations = int(phys["noslip_iterations"])
    opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{phys['solver'].upper()}")
    opt.iterations = int(phys["iterations"])
    opt.tolerance = float(phys["tolerance"])
    opt.gravity = np.asarray(phys["gravity"], dtype=float)


def _world_geom(parent: mujoco.MjsBody, name: str, **kw: Any) -> mujoco.MjsGeom:
    g = parent.add_geom(name=name, **kw)
    g.contype = WORLD_CONTYPE
    g.conaffinity = WORLD_CONAFFINITY
    return g


def _add_scene(spec: mujoco.MjSpec, cfg: WorldConfig) -> None:
    wb = spec.worldbody
    raw = cfg.raw
    spec.add_texture(name="floor_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=300, height=300,
                     rgb1=[0.30, 0.32, 0.35], rgb2=[0.25, 0.27, 0.30])
    spec.add_material(name="floor_mat", textures=["", "floor_grid"], texrepeat=[6, 6])
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=256, height=256,
                     rgb1=[0.6, 0.7, 0.8], rgb2=[0.1, 0.1, 0.15])
    fx, fy = (float(v) for v in raw["floor"]["size"])
    _world_geom(wb, "floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[fx, fy, 0.05],
                material="floor_mat")
    wb.add_light(name="key_light", pos=[0.6, 0.6, 2.5], dir=[-0.1, -0.3, -1.0],
                 diffuse=[0.7, 0.7, 0.7], castshadow=True)
    wb.add_light(name="fill_light", pos=[-0.5, -1.0, 2.0], dir=[0.4, 0.5, -1.0],
                 diffuse=[0.3, 0.3, 0.3], castshadow=False)

    t = raw["table"]
    cx, cy = (float(v) for v in t["center"])
    sx, sy = (float(v) / 2 for v in t["size"])
    top, th, leg = cfg.table_top, float(t["thickness"]), float(t["leg_size"]) / 2
    table = wb.add_body(name="table", pos=[cx, cy, 0.0])
    _world_geom(table, "table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, th / 2],
                pos=[0, 0, top - th / 2], rgba=t["rgba"], friction=t["friction"])
    for i, (lx, ly) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        g = table.add_geom(name=f"table_leg_{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                           size=[leg, leg, (top - th) / 2],
                           pos=[lx * (sx - leg), ly * (sy - leg), (top - th) / 2],
                           rgba=[0.3, 0.25, 0.2, 1.0])
        g.contype = g.conaffinity = 0

    for z in cfg.zones.values():
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 0.0, 1.0]), z.yaw)
        # The zone's extent (x in [-1, 1]) drawn as a thin translucent strip; the site is its frame.
        wb.add_site(name=f"{z.name}_frame", pos=z.origin, quat=quat,
                    type=mujoco.mjtGeom.mjGEOM_BOX, size=[z.half_width, 0.06, 0.0005],
                    rgba=[0.2, 0.8, 0.9, 0.35])

    fric = raw["object_friction"]
    for obj in cfg.objects.values():
        body = wb.add_body(name=obj.name, mocap=True, pos=cfg.park_pose(obj.name))
        if obj.shape == "box":
            _world_geom(body, f"{obj.name}_geom", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[obj.width / 2, obj.length / 2, obj.height / 2],
                        pos=[0, 0, obj.height / 2], rgba=obj.rgba, friction=fric)
        else:
            mesh = spec.add_mesh(name=f"{obj.name}_mesh")
            mesh.uservert = object_vertices(obj).ravel().tolist()
            mesh.needsdf = 1  # without an SDF octree the tactile sensor ignores mesh geoms
            _world_geom(body, f"{obj.name}_geom", type=mujoco.mjtGeom.mjGEOM_MESH,
                        meshname=mesh.name, rgba=obj.rgba, friction=fric)
        body.add_site(name=f"{obj.name}_frame", size=[0.003, 0.003, 0.003], group=4)


def _add_tactile(spec: mujoco.MjSpec, cfg: WorldConfig) -> None:
    """Put a supersampled plate mesh on the pad face and a tactile sensor on it."""
    tac = cfg.tactile
    ss = int(tac["supersample"])
    rows, cols, pitch = int(tac["rows"]), int(tac["cols"]), float(tac["pitch"])
    site = spec.site(cfg.robot["tool_site"])
    pad = spec.body(cfg.robot["pad_body"])
    thickness = 1e-4  # the builtin plate sits at -scale_z in its frame; keep it thin and shift
    mesh = spec.add_mesh(name=TACTILE_MESH)
    mesh.make_plate(resolution=[rows * ss, cols * ss])
    mesh.scale = [rows * pitch / 2, cols * pitch / 2, thickness]
    face = np.asarray(site.pos, dtype=float)
    g = pad.add_geom(name=TACTILE_GEOM, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=TACTILE_MESH,
                     pos=face + np.array([0.0, 0.0, thickness]), group=4,
                     rgba=[0.9, 0.2, 0.2, 0.5])
    g.contype = g.conaffinity = 0
    g.mass = 0.0
    g.density = 0.0
    spec.add_sensor(name=TACTILE_SENSOR, type=mujoco.mjtSensor.mjSENS_TACTILE,
                    objtype=mujoco.mjtObj.mjOBJ_MESH, objname=TACTILE_MESH,
                    reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=TACTILE_GEOM)


def _add_joint_impedance(spec: mujoco.MjSpec, cfg: WorldConfig) -> None:
    """Make the robot's 1 kHz joint-impedance loop native MuJoCo actuators.

    Why: evaluating tau = K (q_cmd - q) - D qdot + g(q) in Python every 1 ms step doubled the
    cost of a free-motion step; as affine actuators (force = K ctrl - K q - D qdot) with
    actuator-routed gravity compensation, the same law runs inside mj_step, and a whole control
    period is one `mj_step(nstep=n)` call. ctrl = q_cmd is clamped to the joint range; the total
    joint torque (law + gravity compensation) to the drive's torque limit. The command-time
    gains are written into actuator_gainprm/biasprm (see HapticSimulator.set_command).
    """
    imp = cfg.impedance
    joints = cfg.joint_names()
    for i, name in enumerate(cfg.actuator_names()):
        act, joint = spec.actuator(name), spec.joint(joints[i])
        tau_max = float(act.ctrlrange[1])
        k, d = float(imp["stiffness"][i]), float(imp["damping"][i])
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.gainprm[0] = k
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.biasprm[0], act.biasprm[1], act.biasprm[2] = 0.0, -k, -d
        act.ctrllimited = 1
        act.ctrlrange = joint.range.copy()
        joint.actgravcomp = 1
        joint.actfrclimited = 1
        joint.actfrcrange = [-tau_max, tau_max]
    robot_root = spec.body(cfg.robot["base_body"])
    stack = [robot_root]
    while stack:
        body = stack.pop()
        body.gravcomp = 1.0
        stack.extend(body.bodies)


def build_spec(cfg: WorldConfig) -> mujoco.MjSpec:
    """MjSpec of the full world: robot description + scene + objects + tactile sensor."""
    spec = mujoco.MjSpec.from_file(str(cfg.description_file()))
    spec.modelname = "haptic_glance_world"
    _add_joint_impedance(spec, cfg)
    _add_options(spec, cfg.raw["physics"])
    _add_scene(spec, cfg)
    _add_tactile(spec, cfg)
    return spec


def build_model(cfg: WorldConfig | str | Path | None = None) -> mujoco.MjModel:
    """Compile the world; ``cfg`` may be a WorldConfig or a path to a world file."""
    if not isinstance(cfg, WorldConfig):
        cfg = WorldConfig.load(cfg)
    return build_spec(cfg).compile()
