"""The joint-impedance law, without MuJoCo."""

from __future__ import annotations

import numpy as np
import pytest
from haptic_sim.impedance import JointImpedance, impedance_torque

N = 7
LO, HI = -np.ones(N), np.ones(N)
TAU = np.full(N, 50.0)
K = np.full(N, 100.0)
D = np.full(N, 10.0)


def make() -> JointImpedance:
    return JointImpedance(LO, HI, TAU, K, D, np.full(N, 1000.0), np.full(N, 50.0), np.zeros(N))


def test_law_is_spring_damper_plus_bias() -> None:
    q = np.linspace(-0.5, 0.5, N)
    qd = np.linspace(0.1, -0.1, N)
    bias = np.arange(N, dtype=float)
    tau = impedance_torque(np.zeros(N), q, qd, K, D, bias, LO, HI, TAU)
    np.testing.assert_allclose(tau, K * (0 - q) - D * qd + bias)


def test_target_clamped_to_joint_limits_and_torque_saturates() -> None:
    q = np.zeros(N)
    tau = impedance_torque(np.full(N, 3.0), q, q, np.full(N, 10.0), D, q, LO, HI, TAU)
    np.testing.assert_allclose(tau, 10.0)  # target clamped to +1 rad -> 10 N m, not 30
    tau = impedance_torque(np.full(N, 1.0), q, q, np.full(N, 500.0), D, q, LO, HI, TAU)
    np.testing.assert_allclose(tau, TAU)
    tau = impedance_torque(np.zeros(N), q, q, K, D, np.full(N, -80.0), LO, HI, TAU)
    np.testing.assert_allclose(tau, -TAU)


def test_holds_last_command_and_none_keeps_gains() -> None:
    imp = make()
    imp.set_command(np.full(N, 0.2), np.full(N, 120.0), np.full(N, 5.0))
    imp.set_command(np.full(N, 0.3))
    np.testing.assert_allclose(imp.stiffness, 120.0)
    np.testing.assert_allclose(imp.damping, 5.0)
    np.testing.assert_allclose(imp.q_cmd, 0.3)
    tau = impedance_torque(imp.q_cmd, np.zeros(N), np.full(N, 0.1), imp.stiffness, imp.damping,
                           np.ones(N), imp.q_min, imp.q_max, imp.tau_max)
    np.testing.assert_allclose(tau, 120.0 * 0.3 - 5.0 * 0.1 + 1.0)


@pytest.mark.parametrize("args", [
    (np.zeros(6),),
    (np.full(N, np.nan),),
    (np.zeros(N), np.full(N, np.inf)),
    (np.zeros(N), np.full(N, -1.0)),
    (np.zeros(N), None, np.full(N, -1.0)),
    (np.zeros(N), np.full(N, 1e6)),
    (np.zeros(N), None, np.full(N, 1e3)),
    (np.zeros((N, 1)),),
])
def test_bad_commands_raise_and_change_nothing(args: tuple) -> None:
    imp = make()
    imp.set_command(np.full(N, 0.1), np.full(N, 123.0), np.full(N, 4.0))
    before = (imp.q_cmd.copy(), imp.stiffness.copy(), imp.damping.copy())
    with pytest.raises(ValueError):
        imp.set_command(*args)
    for a, b in zip(before, (imp.q_cmd, imp.stiffness, imp.damping), strict=True):
        np.testing.assert_array_equal(a, b)
