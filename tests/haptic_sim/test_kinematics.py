"""FK, Jacobian, IK and the zone glance-pose helper."""

from __future__ import annotations

import numpy as np
import pytest
from haptic_common.zones import PHI_LIMIT, mat_to_quat, zone_sensor_pose
from haptic_description.kinematics import Kinematics, orientation_error, quat_to_mat
from haptic_sim.simulator import HapticSimulator
from haptic_sim.world import WorldConfig


def test_fk_matches_simulator_and_bare_description(shared_sim: HapticSimulator,
                                                   kin: Kinematics) -> None:
    shared_sim.reset()
    pos, quat = kin.fk(shared_sim.home)
    spos, squat = shared_sim.sensor_pose()
    np.testing.assert_allclose(pos, spos, atol=1e-12)
    np.testing.assert_allclose(quat, squat, atol=1e-12)
    bare = Kinematics.from_description()
    p2, q2 = bare.fk(shared_sim.home)
    np.testing.assert_allclose(p2, pos, atol=1e-12)
    np.testing.assert_allclose(q2, quat, atol=1e-12)


def test_jacobian_matches_finite_differences(kin: Kinematics) -> None:
    q = np.array([0.3, -0.6, 0.2, 1.5, -0.4, -0.7, 0.5])
    jac = kin.jacobian(q)
    p0, r0 = kin.fk(q)
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        p1, r1 = kin.fk(q + dq)
        np.testing.assert_allclose((p1 - p0) / eps, jac[:3, i], atol=1e-5)
        np.testing.assert_allclose(orientation_error(r1, r0) / eps, jac[3:, i], atol=1e-5)


def test_ik_round_trip_random_configurations(kin: Kinematics) -> None:
    rng = np.random.default_rng(7)
    home = np.array([0.0, -0.57, 0.0, 1.76, 0.0, -0.82, -1.57])
    n_ok = 0
    for _ in range(40):
        q_true = np.clip(home + rng.uniform(-0.6, 0.6, 7), kin.lower, kin.upper)
        pos, quat = kin.fk(q_true)
        q, ok = kin.ik(pos, quat, home)
        if ok:
            n_ok += 1
            p2, r2 = kin.fk(q)
            assert np.linalg.norm(p2 - pos) < 1e-5
            assert np.linalg.norm(orientation_error(quat, r2)) < 1e-4
            assert np.all(q >= kin.lower) and np.all(q <= kin.upper)
    assert n_ok >= 38


def test_rotation_helpers() -> None:
    q = np.array([0.3, -0.2, 0.9, 0.1])
    q /= np.linalg.norm(q)
    np.testing.assert_allclose(mat_to_quat(quat_to_mat(q)), q, atol=1e-12)
    with pytest.raises(ValueError):
        mat_to_quat(np.diag([1.0, 1.0, -1.0]))  # improper


def test_zone_sensor_pose_geometry(config: WorldConfig) -> None:
    z = config.zones["zone_1"]
    t = zone_sensor_pose(z, 0.5, 0.0, 0.08)
    np.testing.assert_allclose(t[:3, 3], z.origin + z.rotation() @ [0.05, 0.0, 0.08])
    np.testing.assert_allclose(t[:3, 2], [0, 0, -1], atol=1e-12)  # face down
    assert np.linalg.det(t[:3, :3]) == pytest.approx(1.0)
    phi = 0.2 * np.pi
    t = zone_sensor_pose(z, 0.0, phi, 0.08)
    zx = z.rotation()[:, 0]
    # Tilt about zone y: the face normal leans towards -zone x for phi > 0.
    assert t[:3, 2] @ zx == pytest.approx(-np.sin(phi))
    assert t[:3, 2] @ [0, 0, 1] == pytest.approx(-np.cos(phi))
    np.testing.assert_allclose(t[:3, 1], z.rotation()[:, 1], atol=1e-12)
    for bad in [(1.5, 0.0, 0.1), (0.0, 0.31 * np.pi, 0.1), (np.nan, 0.0, 0.1)]:
        with pytest.raises(ValueError):
            zone_sensor_pose(z, *bad)


def test_every_zone_glance_pose_is_reachable(config: WorldConfig, kin: Kinematics,
                                             shared_sim: HapticSimulator) -> None:
    for z in config.zones.values():
        for x in (-1.0, 0.0, 1.0):
            for phi in (-PHI_LIMIT, 0.0, PHI_LIMIT):
                for h in (0.0, 0.10):
                    q, ok = kin.ik_matrix(zone_sensor_pose(z, x, phi, h), shared_sim.home)
                    assert ok, (z.name, x, phi, h)
                    margin = np.minimum(q - kin.lower, kin.upper - q).min()
                    assert margin > 0.1, (z.name, x, phi, h, margin)
