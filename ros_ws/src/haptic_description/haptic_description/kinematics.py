"""Forward kinematics, Jacobian and damped-least-squares IK of a site on the robot description.

Works on any MjModel that contains the LWR4 description (the bare MJCF or the full world), using
a private MjData so it never disturbs a running simulation. The controllers and the simulator
share it; it needs mujoco (the MJCF is the one robot description) but no simulator.

Quaternions are (w, x, y, z), MuJoCo's order. Positions and rotations are in the world frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from haptic_common.zones import mat_to_quat

from .robot import default_robot


def quat_to_mat(quat: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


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


class Kinematics:
    """FK / Jacobian / IK of one site, driven by the named hinge joints."""

    def __init__(self, model: mujoco.MjModel, site: str | None = None,
                 joints: Sequence[str] | None = None, damping: float = 0.05) -> None:
        robot = default_robot()
        site = site or robot.robot["tool_site"]
        joints = tuple(joints) if joints is not None else robot.joints
        self.model = model
        self.joint_names = tuple(joints)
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
        path = path if path is not None else default_robot().description_file()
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
