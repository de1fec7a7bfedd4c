"""The compiled world: robot description, scene, objects and tactile sensor."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from haptic_description import robot
from haptic_sim import paths, world
from haptic_sim.tactile import TactileArray

DH_D = [0.3105, 0.0, 0.4, 0.0, 0.39, 0.0, 0.078]
DH_ALPHA = [np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0]
CAD_MASSES = [2.30, 2.30, 2.30, 2.30, 1.60, 1.49, 0.11]  # links 1-7


def dh_flange(q: np.ndarray, base_z: float) -> np.ndarray:
    t = np.eye(4)
    t[2, 3] = base_z
    for qi, d, a in zip(q, DH_D, DH_ALPHA, strict=True):
        c, s, ca, sa = np.cos(qi), np.sin(qi), np.cos(a), np.sin(a)
        t = t @ np.array([[c, -s * ca, s * sa, 0], [s, c * ca, -c * sa, 0], [0, sa, ca, d],
                          [0, 0, 0, 1]])
    return t


@pytest.fixture(scope="module")
def model(config: world.WorldConfig) -> mujoco.MjModel:
    return world.build_model(config)


def test_description_is_found_and_compiles_alone() -> None:
    path = robot.description_path()
    assert path.is_file()
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nq == 7 and m.nu == 7
    assert paths.config_path().is_file()


def test_flange_matches_standard_dh(model: mujoco.MjModel, config: world.WorldConfig) -> None:
    d = mujoco.MjData(model)
    base_z = model.body("lwr_base").pos[2]
    sid = model.site("lwr_flange").id
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, 7)
        d.qpos[:7] = q
        mujoco.mj_kinematics(model, d)
        t = dh_flange(q, base_z)
        np.testing.assert_allclose(d.site_xpos[sid], t[:3, 3], atol=1e-12)
        np.testing.assert_allclose(d.site_xmat[sid].reshape(3, 3), t[:3, :3], atol=1e-12)


def test_joint_limits_masses_and_torque_limits(model: mujoco.MjModel,
                                               config: world.WorldConfig) -> None:
    names = config.joint_names()
    assert names == [f"lwr_joint_{i}" for i in range(1, 8)]
    deg = np.degrees(model.jnt_range[[model.joint(n).id for n in names], 1])
    np.testing.assert_allclose(deg, [170, 120, 170, 120, 170, 120, 170], atol=1e-3)
    masses = [model.body(f"lwr_link_{i}").mass[0] for i in range(1, 8)]
    np.testing.assert_allclose(masses, CAD_MASSES)
    assert model.body("lwr_base").mass[0] == pytest.approx(1.21)
    jids = [model.joint(n).id for n in names]
    np.testing.assert_allclose(model.jnt_actfrcrange[jids, 1], [176, 176, 100, 100, 100, 38, 38])
    # The impedance actuators take joint targets: their ctrl range is the joint range.
    act = [model.actuator(n).id for n in config.actuator_names()]
    np.testing.assert_allclose(model.actuator_ctrlrange[act], model.jnt_range[jids])


def test_collision_filter_robot_never_self_collides(model: mujoco.MjModel) -> None:
    robot = [g for g in range(model.ngeom) if model.geom_contype[g] == 1]
    world_geoms = [g for g in range(model.ngeom) if model.geom_contype[g] == 2]
    assert model.geom("myrmex_pad").id in robot and model.geom("table_top").id in world_geoms
    for a in robot:
        for b in robot:
            assert not (model.geom_contype[a] & model.geom_conaffinity[b])
    pad = model.geom("myrmex_pad").id
    assert model.geom_priority[pad] == 1
    np.testing.assert_allclose(model.geom_solref[pad], [0.1, 1.0])


def test_pad_face_protrudes_beyond_rim(model: mujoco.MjModel) -> None:
    face = model.site("myrmex_sensor").pos[2]
    pad = model.geom("myrmex_pad")
    rim = model.geom("myrmex_rim_px")
    assert pad.pos[2] + pad.size[2] == pytest.approx(face)
    assert rim.pos[2] + rim.size[2] < face - 5e-4
    np.testing.assert_allclose(pad.size[:2], [0.04, 0.04])


def test_tactile_plate_lies_on_the_sensing_face(model: mujoco.MjModel,
                                               config: world.WorldConfig) -> None:
    ss = config.tactile["supersample"]
    verts = TactileArray.vertices_in_site(model, "myrmex_sensor")
    assert verts.shape == (256 * ss * ss, 3)
    np.testing.assert_allclose(verts[:, 2], 0.0, atol=1e-9)
    half = 0.04 - 0.005 / ss / 2
    np.testing.assert_allclose(verts[:, :2].min(0), [-half, -half], atol=1e-7)
    np.testing.assert_allclose(verts[:, :2].max(0), [half, half], atol=1e-7)
    sensor = model.sensor(world.TACTILE_SENSOR)
    assert sensor.dim[0] == 3 * len(verts)
    tg = model.geom(world.TACTILE_GEOM)
    assert tg.contype[0] == 0 and tg.conaffinity[0] == 0


def test_zones_and_objects(model: mujoco.MjModel, config: world.WorldConfig) -> None:
    assert len(config.zones) >= 2 and set(config.objects) == {
        "cuboid", "prism", "half_cylinder", "house"}
    top = config.table_top
    for z in config.zones.values():
        assert z.half_width == pytest.approx(0.10)
        assert z.origin[2] == pytest.approx(top)
        np.testing.assert_allclose(model.site(f"{z.name}_frame").pos, z.origin)
    for o in config.objects.values():
        b = model.body(o.name)
        assert b.mocapid[0] >= 0, "objects are mocap bodies (instant placement)"
        assert b.pos[2] < -0.5, "unplaced objects wait below the floor"
        assert 0.09 <= o.width <= 0.11 and 0.09 <= o.length <= 0.11
        assert 0.045 <= o.height <= 0.06
        if o.shape != "box":
            v = world.object_vertices(o)
            np.testing.assert_allclose(v.min(0), [-o.width / 2, -o.length / 2, 0.0], atol=1e-9)
            assert o.height - 0.002 <= v[:, 2].max() <= o.height + 1e-9
            assert model.mesh(f"{o.name}_mesh").id >= 0


def test_physics_options(model: mujoco.MjModel, config: world.WorldConfig) -> None:
    assert model.opt.timestep == pytest.approx(config.raw["physics"]["timestep"])
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == pytest.approx(10.0)
    assert model.opt.noslip_iterations == config.raw["physics"]["noslip_iterations"]
