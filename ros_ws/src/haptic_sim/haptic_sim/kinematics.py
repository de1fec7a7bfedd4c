"""Forward kinematics, Jacobian and damped-least-squares IK of a site on the robot description.

Works on any MjModel that contains the LWR4 description (the bare MJCF or the full world), using
a private MjData so it never disturbs a running simulation. The controller package reuses it, so
it depends on nothing but mujoco and numpy (plus the Zone type for the glance-pose helper).

Quaternions are (w, x, y, z), MuJoCo's order. Positions and rotations are in the world frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from . import paths

DEFAULT_SITE = "myrmex_sensor"
DEFAULT_JOINTS = tuple(f"lwr_joint_{i}" for i in range(1, 8))
PHI_LIMIT = 0.3 * np.pi


class ZoneLike(Protocol):
    """Anything with a zone frame (haptic_sim.world.Zone satisfies this)."""

    origin: np.ndarray
    half_width: float

    def rotation(self) -> np.ndarray: ...


def quat_to_mat(quat: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z, with w >= 0) of a proper 3x3 rotation matrix."""
    mat = np.asarray(mat, dtype=float)
    if abs(np.linalg.det(mat) - 1.0) > 1e-6:
        raise ValueError("rotation matrix must be proper (det = +1)")
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.ravel())
    return quat if quat[0] >= 0 else -quat


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def orientation_error(quat_target: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """World-frame rotation vector (log map) taking ``quat`` to ``quat_target``."""
    neg = np.zeros(4)
    err = np.zeros(4)
    mujoco.mju_negQuat(neg, quat)
    mujoco.mju_mulQuat(err, quat_target, neg)
    if err[0] < 0:  # shortest way round
        err = -err
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, err, 1.0)
    return vel


def zone_sensor_pose(zone: ZoneLike, x: float, phi: float, height: float) -> np.ndarray:
    """World 4x4 pose of the sensor frame for a glance at (x, phi) in ``zone``.

    The pad face centre sits ``height`` above the zone surface at x * half_width along the zone's
    x axis; the face points down (sensor z = -zone z) and is then tilted by ``phi`` about the
    zone's y axis: R = R_zone Ry(phi) Ry(pi). So sensor y = zone y and sensor x = -zone x when
    phi = 0 (the LWR4 reaches face-down poses by bending in its x-z plane, which flips x).
    """
    vals = np.array([x, phi, height], dtype=float)
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"glance parameters must be finite, got x={x}, phi={phi}, h={height}")
    if abs(x) > 1.0 + 1e-9:
        raise ValueError(f"x must be in [-1, 1], got {x}")
    if abs(phi) > PHI_LIMIT + 1e-9:
        raise ValueError(f"phi must be in [-0.3 pi, 0.3 pi], got {phi}")
    rz = zone.rotation()
    pose = np.eye(4)
    pose[:3, :3] = rz @ rot_y(phi + np.pi)
    pose[:3, 3] = np.asarray(zone.origin) + rz @ np.array([x * zone.half_width, 0.0, height])
    return pose


class Kinematics:
    """FK / Jacobian / IK of one site, driven by the named hinge joints."""

    def __init__(self, model: mujoco.MjModel, site: str = DEFAULT_SITE,
                 joints: Sequence[str] = DEFAULT_JOINTS, damping: float = 0.05) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = model.site(site).id
        ids = [model.joint(j).id for j in joints]
        self.qadr = np.array([model.jnt_qposadr[i] for i in ids])
        self.dadr = np.array([model.jnt_dofadr[i] for i in ids])
        self.lower = model.jnt_range[ids, 0].copy()
        self.upper = model.jnt_range[ids, 1].copy()
        self.damping = float(damping)
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    @classmethod
    def from_description(cls, path: str | Path | None = None, **kw: Any) -> Kinematics:
        """Kinematics on the bare robot MJCF (default: the package's description)."""
        path = path if path is not None else paths.description_path()
        return cls(mujoco.MjModel.from_xml_path(str(path)), **kw)

    @property
    def n(self) -> int:
        return len(self.qadr)

    def _update(self, q: Sequence[float]) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"q must have shape ({self.n},), got {q.shape}")
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def fk(self, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Site position (3,) and quaternion (w, x, y, z) in the world frame."""
        self._update(q)
        return self._pose()

    def fk_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Site pose as a 4x4 homogeneous matrix."""
        self._update(q)
        t = np.eye(4)
        t[:3, :3] = self.data.site_xmat[self.site_id].reshape(3, 3)
        t[:3, 3] = self.data.site_xpos[self.site_id]
        return t

    def _pose(self) -> tuple[np.ndarray, np.ndarray]:
        pos = self.data.site_xpos[self.site_id].copy()
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self.site_id])
        return pos, quat

    def _jac(self) -> np.ndarray:
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return np.vstack([self._jacp[:, self.dadr], self._jacr[:, self.dadr]])

    def jacobian(self, q: Sequence[float]) -> np.ndarray:
        """Geometric Jacobian (6, n): rows are [linear; angular] velocity in the world frame."""
        self._update(q)
        return self._jac()

    def ik(self, pos: Sequence[float], quat: Sequence[float], q0: Sequence[float],
           max_iter: int = 200, tol_pos: float = 1e-5, tol_rot: float = 1e-4,
           max_step: float = 0.3) -> tuple[np.ndarray, bool]:
        """Damped least squares from ``q0``; returns (q within joint limits, converged).

        dq = J^T (J J^T + lambda^2 I)^-1 e with e = [position error; log-map rotation error]; the
        damping keeps steps bounded near singularities, and starting from q0 keeps warm tracking
        on the same IK branch.
        """
        target_p = np.asarray(pos, dtype=float)
        target_q = np.asarray(quat, dtype=float)
        target_q = target_q / np.linalg.norm(target_q)
        q = np.clip(np.asarray(q0, dtype=float).copy(), self.lower, self.upper)
        lam2 = self.damping**2 * np.eye(6)
        for _ in range(max_iter):
            self._update(q)
            p, qt = self._pose()
            err = np.concatenate([target_p - p, orientation_error(target_q, qt)])
            if np.linalg.norm(err[:3]) < tol_pos and np.linalg.norm(err[3:]) < tol_rot:
                return q, True
            jac = self._jac()
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2, err)
            # Joints pinned at a limit and pushed outward are taken out of this step, so the
            # others compensate instead of the solve stalling against the limit.
            pinned = ((q <= self.lower) & (dq < 0)) | ((q >= self.upper) & (dq > 0))
            if pinned.any():
                jac[:, pinned] = 0.0
                dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2, err)
            big = np.abs(dq).max()
            if big > max_step:
                dq *= max_step / big
            q = np.clip(q + dq, self.lower, self.upper)
        self._update(q)
        p, qt = self._pose()
        ok = (np.linalg.norm(target_p - p) < tol_pos
              and np.linalg.norm(orientation_error(target_q, qt)) < tol_rot)
        return q, bool(ok)

    def ik_matrix(self, pose: np.ndarray, q0: Sequence[float],
                  **kw: Any) -> tuple[np.ndarray, bool]:
        """IK for a 4x4 target pose (keyword arguments as for ``ik``)."""
        return self.ik(pose[:3, 3], mat_to_quat(pose[:3, :3]), q0, **kw)
