"""HapticSimulator: F/T, holding, commands, placement, determinism, contact stability."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from haptic_bringup.render import glance
from haptic_common.zones import zone_sensor_pose
from haptic_description.kinematics import Kinematics, orientation_error
from haptic_sim.simulator import HapticSimulator


def test_free_space_ft_reads_tool_weight(sim: HapticSimulator) -> None:
    m = sim.model
    # Everything below the sensing point: tool side of the F/T body + Myrmex housing and pad.
    expected = (m.body("ft_sensor").mass[0] + m.body("myrmex").mass[0]) * 9.81
    assert sim.tool_weight() == pytest.approx(expected)
    sim.step(500)
    f, t = sim.wrench()
    assert np.linalg.norm(f) == pytest.approx(expected, abs=2e-3)
    # Pad faces down at home: the weight pulls along the sensor's -z.
    assert f[2] == pytest.approx(-expected, abs=2e-3)
    assert np.linalg.norm(t) < 1e-3  # the tool's centre of mass is on the sensor axis


def test_holds_home_and_a_commanded_pose_within_1mm(sim: HapticSimulator) -> None:
    p0, _ = sim.sensor_pose()
    sim.step(1000)
    assert np.linalg.norm(sim.sensor_pose()[0] - p0) < 1e-3
    kin = Kinematics(sim.model)
    target = zone_sensor_pose(sim.config.zones["zone_2"], 0.4, 0.15 * np.pi, 0.12)
    q, ok = kin.ik_matrix(target, sim.home)
    assert ok
    sim.set_command(q)
    sim.step(2500)
    pos, quat = sim.sensor_pose()
    assert np.linalg.norm(pos - target[:3, 3]) < 1e-3
    assert np.linalg.norm(orientation_error(kin.fk(q)[1], quat)) < 5e-3
    qd = sim.joint_state()[1]
    assert np.abs(qd).max() < 1e-3
    # Stop commanding: the robot keeps holding the last target.
    sim.step(1000)
    assert np.linalg.norm(sim.sensor_pose()[0] - target[:3, 3]) < 1e-3


def test_torques_respect_limits(sim: HapticSimulator) -> None:
    far = sim.home + np.array([1.0, 0.5, -1.0, -0.5, 1.0, 0.8, 1.0])
    sim.set_command(far, stiffness=np.full(7, 2000.0), damping=np.full(7, 5.0))
    for _ in range(20):
        sim.step(10)
        _, _, tau = sim.joint_state()
        assert np.all(np.abs(tau) <= sim.tau_max + 1e-9)
    assert np.isclose(np.abs(tau), sim.tau_max).any(), "some drive should be saturated"


@pytest.mark.parametrize("q, k, d", [
    (np.zeros(6), None, None),
    (np.full(7, np.nan), None, None),
    ([0, 0, 0, 0, 0, 0, np.inf], None, None),
    (np.zeros(7), np.full(7, -1.0), None),
    (np.zeros(7), np.full(3, 1.0), None),
    (np.zeros(7), None, np.full(7, np.nan)),
])
def test_bad_commands_raise_and_keep_the_previous_one(sim: HapticSimulator, q: object,
                                                      k: object, d: object) -> None:
    before = sim.command()
    with pytest.raises(ValueError):
        sim.set_command(q, k, d)  # type: ignore[arg-type]
    for a, b in zip(before, sim.command(), strict=True):
        np.testing.assert_array_equal(a, b)


def test_place_object_moves_and_parks(sim: HapticSimulator) -> None:
    z1, z2 = sim.config.zones["zone_1"], sim.config.zones["zone_2"]
    sim.place_object("prism", "zone_1", dx=0.01, dy=-0.02, dyaw=0.3)
    bid = sim.model.body("prism").id
    expect = z1.origin + z1.rotation() @ np.array([0.01, -0.02, 0.0])
    np.testing.assert_allclose(sim.data.xpos[bid], expect, atol=1e-12)
    yaw = np.arctan2(sim.data.xmat[bid][3], sim.data.xmat[bid][0])
    assert yaw == pytest.approx(z1.yaw + 0.3)
    sim.place_object("prism", "zone_2")  # moves, zone_1 is now empty
    np.testing.assert_allclose(sim.data.xpos[bid], z2.origin, atol=1e-12)
    assert sim.placements() == {"zone_2": {"object": "prism", "dx": 0.0, "dy": 0.0, "dyaw": 0.0}}
    sim.place_object("house", "zone_2")  # replaces: prism is parked
    assert sim.data.xpos[bid][2] < -0.5
    sim.place_object(None, "zone_2")
    assert sim.placements() == {}
    assert sim.data.xpos[sim.model.body("house").id][2] < -0.5
    sim.place_object("cuboid", "zone_1")
    sim.reset()  # placements survive a reset
    assert sim.placements()["zone_1"]["object"] == "cuboid"
    np.testing.assert_allclose(sim.data.xpos[sim.model.body("cuboid").id], z1.origin)


@pytest.mark.parametrize("args", [
    ("sphere", "zone_1"), ("cuboid", "zone_9"), (None, "nowhere"),
    ("cuboid", "zone_1", np.nan), ("cuboid", "zone_1", 0.0, np.inf),
    ("cuboid", "zone_1", 0.0, 0.0, np.nan), ("cuboid", "zone_1", "a"),
    ("cuboid", "zone_1", 0.5),
])
def test_bad_placement_raises_and_changes_nothing(sim: HapticSimulator, args: tuple) -> None:
    sim.place_object("house", "zone_1", dx=0.01)
    before = (sim.data.mocap_pos.copy(), sim.data.mocap_quat.copy(), sim.placements())
    with pytest.raises(ValueError):
        sim.place_object(*args)
    np.testing.assert_array_equal(sim.data.mocap_pos, before[0])
    np.testing.assert_array_equal(sim.data.mocap_quat, before[1])
    assert sim.placements() == before[2]


def run_script(sim: HapticSimulator) -> tuple[np.ndarray, ...]:
    sim.place_object("half_cylinder", "zone_1", dx=0.01)
    r = glance(sim, "zone_1", 0.1, 0.1 * np.pi, until_event=True)
    sim.step(50)
    q, qd, tau = sim.joint_state()
    f, t = sim.wrench()
    return (q, qd, tau, f, t, sim.tactile_image(), np.array([sim.time]), r.image,
            sim.data.sensordata.copy())


def test_deterministic_same_seed_same_commands(config: object) -> None:
    a, b = HapticSimulator(config, seed=3), HapticSimulator(config, seed=3)  # type: ignore[arg-type]
    ra, rb = run_script(a), run_script(b)
    for x, y in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(x, y)
    a.reset()
    for x, y in zip(ra, run_script(a), strict=True):
        np.testing.assert_array_equal(x, y)


def test_contact_is_stable_with_little_creep(sim: HapticSimulator) -> None:
    """Press the cuboid top 1 cm past contact (~7 N) for 1 s: no explosion, < 2 mm creep."""
    kin = Kinematics(sim.model)
    sim.place_object("cuboid", "zone_2")
    r = glance(sim, "zone_2", 0.0, 0.0, until_event=True)
    assert r.image is not None and r.image.max() >= 0.25  # the tactile event
    height = r.sensor_pos[2] - sim.config.zones["zone_2"].origin[2]
    q, _ = kin.ik_matrix(zone_sensor_pose(sim.config.zones["zone_2"], 0.0, 0.0, height - 0.01),
                         sim.command()[0])
    sim.set_command(q)
    sim.step(300)
    p0 = sim.sensor_pose()[0]
    forces = []
    for _ in range(10):
        sim.step(100)
        forces.append(sim.wrench()[0][2] + sim.tool_weight())
        assert np.abs(sim.joint_state()[1]).max() < 0.05
    p1 = sim.sensor_pose()[0]
    assert np.linalg.norm((p1 - p0)[:2]) < 2e-3
    assert 3.0 < np.mean(forces) < 20.0 and np.ptp(forces) < 0.5
    img = sim.tactile_image()
    assert img.min() > 0.2 and img.mean() > 0.3  # full contact, pressed deeper than at trigger


def test_info_and_time(sim: HapticSimulator) -> None:
    info = sim.info()
    assert info["joint_names"] == [f"lwr_joint_{i}" for i in range(1, 8)]
    assert set(info["objects"]) == {"cuboid", "prism", "half_cylinder", "house"}
    assert set(info["zones"]) >= {"zone_1", "zone_2"}
    assert info["timestep"] == pytest.approx(0.001)
    assert info["tactile_shape"] == [16, 16]
    t0 = sim.time
    sim.step(7)
    assert sim.time == pytest.approx(t0 + 7 * sim.timestep)
    q, qd, tau = sim.joint_state()
    assert q.shape == qd.shape == tau.shape == (7,)
    assert sim.tactile_image().dtype == np.float32


def test_native_impedance_matches_the_reference_law(sim: HapticSimulator) -> None:
    """The in-MuJoCo actuators apply exactly tau = K (q_cmd - q) - D qdot + g(q), clamped."""
    from haptic_sim.impedance import impedance_torque

    target = sim.home + np.array([0.05, -0.04, 0.03, 0.02, -0.05, 0.04, 0.1])
    k, d = np.array([250.0, 280, 140, 120, 50, 30, 15]), np.array([15.0, 18, 8, 7, 3, 2, 1])
    sim.set_command(target, stiffness=k, damping=d)
    sim.step(37)
    m, data = sim.model, sim.data
    q, qd, _ = sim.joint_state()
    mujoco.mj_forward(m, data)  # evaluate the actuators at the current state
    expected = impedance_torque(target, q, qd, k, d, data.qfrc_gravcomp[:7], sim.q_min,
                                sim.q_max, sim.tau_max)
    got = data.qfrc_actuator[:7]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
