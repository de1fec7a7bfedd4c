"""CartesianTrajectory / MotionLimits: bounds hold when sampled finely, exact goal, shortest arc."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from haptic_glance_controller.trajectory import (
    CartesianTrajectory,
    MotionLimits,
    as_unit_quat,
    quat_angle,
)


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


CASES = [
    # (start, goal, start quat, goal quat, limits): long line, pure rotation, mixed, short hop
    ([0.5, 0.0, 1.0], [0.5, 0.3, 0.85], [1, 0, 0, 0], [1, 0, 0, 0], MotionLimits()),
    ([0.5, 0.0, 1.0], [0.5, 0.0, 1.0], [1, 0, 0, 0], axis_angle([0, 1, 0], 2.0),
     MotionLimits(0.2, 1.0, 0.8, 2.0)),
    ([0.4, -0.2, 0.9], [0.6, 0.2, 0.8], axis_angle([1, 1, 0], 0.3), axis_angle([0, 0, 1], -1.2),
     MotionLimits(0.3, 0.5, 1.5, 6.0)),
    ([0.5, 0.2, 0.85], [0.5, 0.2, 0.849], [0, 1, 0, 0], [0, 1, 0, 0], MotionLimits(0.02, 0.5)),
]


@pytest.mark.parametrize("start, goal, q0, q1, lim", CASES)
def test_limits_hold_when_sampled_finely(start, goal, q0, q1, lim) -> None:
    traj = CartesianTrajectory(start, q0, goal, q1, lim)
    dt = 1e-4
    ts = np.arange(-5 * dt, traj.duration + 5 * dt, dt)
    samples = [traj.sample(t) for t in ts]
    pos = np.array([s[0] for s in samples])
    quats = [s[1] for s in samples]
    vel = np.linalg.norm(np.diff(pos, axis=0), axis=1) / dt
    acc = np.linalg.norm(np.diff(pos, 2, axis=0), axis=1) / dt**2
    ang = np.array([quat_angle(a, b) for a, b in itertools.pairwise(quats)]) / dt
    ang_acc = np.abs(np.diff(ang)) / dt
    assert vel.max() <= lim.max_linear_velocity * (1 + 1e-6)
    assert acc.max() <= lim.max_linear_acceleration * (1 + 1e-3) + 1e-6
    assert ang.max() <= lim.max_angular_velocity * (1 + 1e-5)
    assert ang_acc.max() <= lim.max_angular_acceleration * (1 + 1e-2) + 1e-3
    # Time-optimal under the bounds: one channel reaches its velocity or acceleration bound.
    lin_v, ang_v = vel.max() / lim.max_linear_velocity, ang.max() / lim.max_angular_velocity
    lin_a = acc.max() / lim.max_linear_acceleration
    ang_a = ang_acc.max() / lim.max_angular_acceleration
    assert max(lin_v, ang_v, lin_a, ang_a) > 0.98
    # Straight line: every sample lies on the segment.
    d = np.asarray(goal, float) - np.asarray(start, float)
    if np.linalg.norm(d) > 0:
        off = np.cross(pos - np.asarray(start, float), d / np.linalg.norm(d))
        assert np.abs(off).max() < 1e-12


@pytest.mark.parametrize("start, goal, q0, q1, lim", CASES)
def test_starts_and_ends_exactly(start, goal, q0, q1, lim) -> None:
    traj = CartesianTrajectory(start, q0, goal, q1, lim)
    p, q = traj.sample(0.0)
    np.testing.assert_array_equal(p, start)
    np.testing.assert_allclose(q, as_unit_quat(q0), atol=1e-15)
    for t in (traj.duration, traj.duration + 1.0):
        p, q = traj.sample(t)
        np.testing.assert_array_equal(p, goal)
        np.testing.assert_array_equal(q, as_unit_quat(q1))
        assert traj.done(t)
    assert not traj.done(0.999 * traj.duration)
    v, w = traj.velocity(traj.duration)
    assert np.linalg.norm(v) == 0.0 and w == 0.0


def test_duration_matches_closed_form() -> None:
    lim = MotionLimits(0.1, 0.5, 10.0, 10.0)
    traj = CartesianTrajectory([0, 0, 0], [1, 0, 0, 0], [0.2, 0, 0], [1, 0, 0, 0], lim)
    # Cruise time + one cosine ramp of T = pi v / (2 a).
    assert traj.duration == pytest.approx(0.2 / 0.1 + math.pi * 0.1 / (2 * 0.5))
    assert np.linalg.norm(traj.velocity(1.0)[0]) == pytest.approx(0.1)  # cruising
    short = CartesianTrajectory([0, 0, 0], [1, 0, 0, 0], [0.002, 0, 0], [1, 0, 0, 0], lim)
    assert short.duration == pytest.approx(math.sqrt(2 * math.pi * 0.002 / 0.5))  # no cruise
    still = CartesianTrajectory([0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [1, 0, 0, 0], lim)
    assert still.duration == 0.0 and still.done(0.0)


def test_orientation_takes_the_shortest_arc() -> None:
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    # 300 deg about z is -60 deg the short way; its quaternion has w < 0.
    q1 = axis_angle([0, 0, 1], math.radians(300))
    assert q1[0] < 0
    traj = CartesianTrajectory([0, 0, 0], q0, [0, 0, 0], q1, MotionLimits())
    assert traj.angle == pytest.approx(math.radians(60))
    mid = traj.sample(traj.duration / 2)[1]
    assert quat_angle(q0, mid) == pytest.approx(math.radians(30), abs=1e-9)
    # z-rotation of the midpoint is -30 deg (not +150 deg).
    yaw = 2 * math.atan2(mid[3], mid[0])
    assert math.remainder(yaw, 2 * math.pi) == pytest.approx(math.radians(-30), abs=1e-9)
    # The double cover: q1 and -q1 give the same motion.
    other = CartesianTrajectory([0, 0, 0], q0, [0, 0, 0], -q1, MotionLimits())
    assert other.duration == pytest.approx(traj.duration)
    for t in np.linspace(0, traj.duration, 7):
        assert quat_angle(traj.sample(t)[1], other.sample(t)[1]) < 1e-9


def test_random_poses_never_exceed_angular_bounds() -> None:
    rng = np.random.default_rng(1)
    lim = MotionLimits(0.3, 1.0, 1.0, 3.0)
    for _ in range(20):
        q0, q1 = random_quat(rng), random_quat(rng)
        traj = CartesianTrajectory(rng.normal(size=3) * 0.1, q0, rng.normal(size=3) * 0.1, q1,
                                   lim)
        assert traj.angle <= math.pi + 1e-12
        ts = np.linspace(0, traj.duration, 2001)
        qs = [traj.sample(t)[1] for t in ts]
        step = max(quat_angle(a, b) for a, b in itertools.pairwise(qs))
        assert step / (ts[1] - ts[0]) <= lim.max_angular_velocity * (1 + 1e-4)
        assert all(abs(np.linalg.norm(q) - 1) < 1e-12 for q in qs)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "fast", None])
@pytest.mark.parametrize("name", ["max_linear_velocity", "max_linear_acceleration",
                                  "max_angular_velocity", "max_angular_acceleration"])
def test_bad_limits_raise(name: str, bad: object) -> None:
    with pytest.raises(ValueError, match=name):
        MotionLimits(**{name: bad})


def test_limit_helpers() -> None:
    base = MotionLimits(0.25, 1.0, 1.0, 4.0)
    assert base.with_defaults(0.02, 0.0, 0.0, 0.0) == MotionLimits(0.02, 1.0, 1.0, 4.0)
    assert MotionLimits.from_dict({"max_linear_velocity": 0.1}).max_linear_velocity == 0.1
    with pytest.raises(ValueError, match="unknown"):
        MotionLimits.from_dict({"max_speed": 0.1})


@pytest.mark.parametrize("q", [[1.01, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0], [math.nan, 1, 0, 0]])
def test_bad_quaternions_raise(q: list[float]) -> None:
    with pytest.raises(ValueError):
        CartesianTrajectory([0, 0, 0], [1, 0, 0, 0], [0, 0, 0.1], q, MotionLimits())


def test_nearly_unit_quaternion_is_normalised() -> None:
    traj = CartesianTrajectory([0, 0, 0], [1.0005, 0, 0, 0], [0, 0, 0.1], [0, 0, 0, 0.9995])
    assert np.linalg.norm(traj.sample(traj.duration)[1]) == pytest.approx(1.0, abs=1e-15)
    with pytest.raises(ValueError):
        CartesianTrajectory([0, 0, math.inf], [1, 0, 0, 0], [0, 0, 0.1], [1, 0, 0, 0])
