"""MujocoArm: the model quantities a KRC reports, checked against MuJoCo and finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from haptic_emulators.arm_physics import MujocoArm, tcp_wrench
from haptic_sim.simulator import HapticSimulator

POSES = [None, np.array([0.4, -0.3, 0.5, 1.2, -0.6, 0.4, 0.8])]  # None: home


@pytest.fixture(scope="module")
def sim() -> HapticSimulator:
    return HapticSimulator(seed=0)


def _at(sim: HapticSimulator, q: np.ndarray | None) -> MujocoArm:
    """The sim at rest at q (home if None), its own data forwarded, and an arm on it."""
    sim.reset()
    if q is not None:
        sim.data.qpos[sim._q_sl] = q
    mujoco.mj_forward(sim.model, sim.data)
    return MujocoArm(sim)


@pytest.mark.parametrize("q", POSES)
def test_mass_matrix_is_mujocos_and_positive_definite(sim: HapticSimulator, q) -> None:
    arm = _at(sim, q)
    mass = arm.mass_matrix()
    full = np.zeros((sim.model.nv, sim.model.nv))
    mujoco.mj_fullM(sim.model, sim.data, full)
    np.testing.assert_allclose(mass, full[sim._v_sl, sim._v_sl], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(mass, mass.T, atol=1e-12)
    assert np.linalg.eigvalsh(mass).min() > 1e-4


@pytest.mark.parametrize("q", POSES)
def test_gravity_is_the_bias_force_at_rest(sim: HapticSimulator, q) -> None:
    arm = _at(sim, q)
    bias = sim.data.qfrc_bias[sim._v_sl]
    np.testing.assert_allclose(arm.gravity(), bias, rtol=1e-9, atol=1e-9)
    assert abs(arm.gravity()[1]) > 1.0  # the shoulder carries the arm: not a zero vector


def test_gravity_ignores_velocity(sim: HapticSimulator) -> None:
    arm = _at(sim, POSES[1])
    g = arm.gravity()
    sim.data.qvel[sim._v_sl] = 1.0  # Coriolis terms are not gravity
    arm._key = None
    np.testing.assert_allclose(arm.gravity(), g, rtol=1e-12)


@pytest.mark.parametrize("q", POSES)
def test_jacobian_is_the_derivative_of_the_tcp_pose(sim: HapticSimulator, q) -> None:
    arm = _at(sim, q)
    jac = arm.jacobian()  # rows x, y, z, rot z, rot y, rot x
    q0 = sim.data.qpos[sim._q_sl].copy()
    pose0 = arm.cart_pose()
    eps = 1e-6
    for j in range(7):
        sim.data.qpos[sim._q_sl] = q0 + eps * np.eye(7)[j]
        pose = arm.cart_pose()
        lin = (pose[:, 3] - pose0[:, 3]) / eps
        skew = (pose[:, :3] @ pose0[:, :3].T - np.eye(3)) / eps  # [w]x
        ang = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
        np.testing.assert_allclose(jac[:3, j], lin, atol=1e-5)
        np.testing.assert_allclose(jac[3:, j], ang[::-1], atol=1e-5)
    sim.data.qpos[sim._q_sl] = q0


def test_cart_pose_is_the_tool_site_in_the_base_frame(sim: HapticSimulator) -> None:
    arm = _at(sim, POSES[1])
    pos, quat = sim.sensor_pose()
    m, d = sim.model, sim.data
    base = m.body(sim.config.robot["base_body"]).id
    rb = d.xmat[base].reshape(3, 3)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    pose = arm.cart_pose()
    np.testing.assert_allclose(pose[:, 3], rb.T @ (pos - d.xpos[base]), atol=1e-9)
    np.testing.assert_allclose(pose[:, :3], rb.T @ rot.reshape(3, 3), atol=1e-9)
    np.testing.assert_allclose(pose[:, :3] @ pose[:, :3].T, np.eye(3), atol=1e-9)


def test_tcp_wrench_explains_the_joint_torques(sim: HapticSimulator) -> None:
    arm = _at(sim, POSES[1])
    jac = arm.jacobian()[[0, 1, 2, 5, 4, 3]]  # back to [linear; angular x, y, z]
    rot = arm.cart_pose()[:, :3]
    f_tool, m_tool = np.array([1.0, -2.0, 5.0]), np.array([0.1, 0.2, -0.3])
    tau = jac.T @ np.concatenate([rot @ f_tool, rot @ m_tool])
    expected = np.concatenate([f_tool, m_tool[::-1]])  # Fx, Fy, Fz, Tz, Ty, Tx
    np.testing.assert_allclose(tcp_wrench(jac, rot, tau), expected, atol=1e-9)
    np.testing.assert_array_equal(tcp_wrench(jac, rot, np.zeros(7)), 0.0)


def test_external_torque_of_a_joint_stop(sim: HapticSimulator) -> None:
    arm = _at(sim, None)
    assert np.allclose(arm.est_ext_torque(), 0.0, atol=1e-6)  # free space at home
    q = sim.data.qpos[sim._q_sl].copy()
    q[0] = arm.q_max[0] + 0.02  # past the upper stop: the stop pushes the joint back
    sim.data.qpos[sim._q_sl] = q
    arm.apply(q, sim.command()[1], sim.command()[2])  # the drive does not fight it
    sim.step(1)
    assert arm.est_ext_torque()[0] < -1.0
    assert np.abs(arm.est_ext_torque()[1:]).max() < 1e-6 * abs(arm.est_ext_torque()[0]) + 1e-3


def test_apply_and_hold(sim: HapticSimulator) -> None:
    arm = _at(sim, None)
    q0, k0, d0 = sim.command()
    target = q0 + 0.01
    arm.apply(target, k0 * 2, d0 * 0.5, np.full(7, 0.25))
    q, k, d = sim.command()
    np.testing.assert_allclose((q, k, d), (target, k0 * 2, d0 * 0.5))
    np.testing.assert_allclose(sim.data.qfrc_applied[sim._v_sl], 0.25)
    with pytest.raises(ValueError):
        arm.apply(target + 0.1, k0, d0 * 1e3)  # damping above the sim's limit
    with pytest.raises(ValueError):
        arm.apply(target, k0, d0, np.full(7, np.nan))
    np.testing.assert_allclose(sim.command()[0], target)  # nothing changed
    np.testing.assert_allclose(sim.data.qfrc_applied[sim._v_sl], 0.25)
    np.testing.assert_allclose(arm.hold(), target)
    np.testing.assert_array_equal(sim.data.qfrc_applied[sim._v_sl], 0.0)
    np.testing.assert_allclose(arm.hold(at_measured=True), sim.joint_state()[0])
    np.testing.assert_allclose(sim.command()[1], k0 * 2)  # gains kept
