"""What an emulated KRC reads from and writes to the MuJoCo arm (haptic_sim.HapticSimulator).

A KRC reports model quantities (mass matrix, gravity torque, Jacobian, TCP frame) at the
measured joint position. They are computed on a scratch MjData holding only that position
(velocity zero), so they are exact for the current posture: the simulator's own data, right
after a step, still holds the kinematics of the pre-step position. The scratch computation is
cached per joint position, so several readings of one cycle cost one update.

Frames and orders (FRI 1.x conventions, what fri_packets documents):
- Cartesian quantities are in the robot base frame (body ``robot.base_body``); the TCP is the
  tool site (``robot.tool_site``, the pad face).
- ``jacobian()`` rows are x, y, z, rot z, rot y, rot x (the FRI order, as estExtTcpFT's
  Fx, Fy, Fz, Tz, Ty, Tx); the rotation rows are angular velocity components in the base frame.
- ``est_tcp_wrench()`` is in the TCP frame, FRI order Fx, Fy, Fz, Tz, Ty, Tx.
- ``est_ext_torque()`` is the generalised force that contacts and joint stops exert on the
  joints (MuJoCo qfrc_constraint of the last step): what a KRC's model-based estimate would
  see, without its model error.

Stepping stays with the caller (HapticSimulator.step); this adapter never steps.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from haptic_sim.simulator import HapticSimulator

N_JOINTS = 7


def _vector(name: str, value: Sequence[float] | np.ndarray, n: int = N_JOINTS) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite values, got {value!r}")
    return arr


def tcp_wrench(jac: np.ndarray, rot: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
    """The TCP wrench that explains joint torques ``tau_ext`` (least squares of J^T w = tau).

    jac: 6 x n Jacobian [linear; angular] in the base frame; rot: TCP orientation in the base
    frame. Returns (Fx, Fy, Fz, Tz, Ty, Tx) in the TCP frame (FRI order).
    """
    if not np.any(tau_ext):  # free space: the common case, no solve
        return np.zeros(6)
    try:  # normal equations of the 7 x 6 system: fast, exact away from singularities
        w = np.linalg.solve(jac @ jac.T, jac @ tau_ext)
    except np.linalg.LinAlgError:
        w = np.linalg.lstsq(jac.T, tau_ext, rcond=None)[0]
    f, m = rot.T @ w[:3], rot.T @ w[3:]
    return np.array([f[0], f[1], f[2], m[2], m[1], m[0]])


class MujocoArm:
    """The arm of one HapticSimulator as a KRC sees it."""

    def __init__(self, sim: HapticSimulator) -> None:
        self.sim = sim
        m = sim.model
        if len(sim.joint_names) != N_JOINTS:
            raise ValueError(f"the arm must have {N_JOINTS} joints, got {len(sim.joint_names)}")
        self.joint_names = tuple(sim.joint_names)
        self.q_min, self.q_max = sim.q_min.copy(), sim.q_max.copy()
        self.tau_max = sim.tau_max.copy()
        self.max_stiffness = sim.impedance.max_stiffness.copy()
        self.max_damping = sim.impedance.max_damping.copy()
        self._dadr = sim._v_sl  # the arm's dofs (a slice when contiguous)
        self._scratch = mujoco.MjData(m)
        self._site = m.site(sim.config.robot["tool_site"]).id
        base = m.body(sim.config.robot["base_body"]).id
        mujoco.mj_kinematics(m, self._scratch)
        self._base_pos = self._scratch.xpos[base].copy()
        self._base_rot = self._scratch.xmat[base].reshape(3, 3).copy()
        self._full_m = np.zeros((m.nv, m.nv))
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._rne = np.zeros(m.nv)
        self._key: bytes | None = None
        self._mass = np.zeros((N_JOINTS, N_JOINTS))
        self._gravity = np.zeros(N_JOINTS)
        self._jac = np.zeros((6, N_JOINTS))  # [linear; angular x, y, z], base frame
        self._pos = np.zeros(3)
        self._rot = np.eye(3)

    # ------------------------------------------------------------------ model quantities
    def _update(self) -> None:
        """Recompute the scratch quantities if the joint position changed since the last one."""
        d = self.sim.data
        key = d.qpos.tobytes()
        if key == self._key:
            return
        m, s = self.sim.model, self._scratch
        s.qpos[:] = d.qpos
        s.qvel[:] = 0.0
        mujoco.mj_kinematics(m, s)
        mujoco.mj_comPos(m, s)
        mujoco.mj_crb(m, s)
        mujoco.mj_fullM(m, s, self._full_m)
        mujoco.mj_rne(m, s, 0, self._rne)  # qvel = 0: the gravity torque alone
        mujoco.mj_jacSite(m, s, self._jacp, self._jacr, self._site)
        dof = self._dadr
        self._mass[:] = self._full_m[dof][:, dof]
        self._gravity[:] = self._rne[dof]
        rb = self._base_rot.T
        self._jac[:3] = rb @ self._jacp[:, dof]
        self._jac[3:] = rb @ self._jacr[:, dof]
        self._pos[:] = rb @ (s.site_xpos[self._site] - self._base_pos)
        self._rot[:] = rb @ s.site_xmat[self._site].reshape(3, 3)
        self._key = key

    def mass_matrix(self) -> np.ndarray:
        """7 x 7 joint-space inertia (kg m^2, rotor armature included) at the measured q."""
        self._update()
        return self._mass.copy()

    def gravity(self) -> np.ndarray:
        """Gravity torque g(q) (N m): what the joints must apply to hold q at rest."""
        self._update()
        return self._gravity.copy()

    def jacobian(self) -> np.ndarray:
        """6 x 7 TCP Jacobian in the base frame, rows x, y, z, rot z, rot y, rot x (FRI)."""
        self._update()
        return self._jac[[0, 1, 2, 5, 4, 3]].copy()

    def cart_pose(self) -> np.ndarray:
        """TCP frame in the base frame as 3 x 4 [R | p] (row-major in the packet)."""
        self._update()
        return np.hstack([self._rot, self._pos[:, None]])

    # ------------------------------------------------------------------ measurements
    def measured(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q rad, qdot rad/s, tau N m): tau is the joint torque applied in the last step
        (impedance law + gravity compensation), the torque sensors' reading."""
        return self.sim.joint_state()

    def est_ext_torque(self) -> np.ndarray:
        """External joint torque (N m): contacts and joint stops on the joints, last step."""
        return self.sim.data.qfrc_constraint[self._dadr].copy()

    def est_tcp_wrench(self) -> np.ndarray:
        """External TCP wrench (N, N m) in the TCP frame, FRI order Fx, Fy, Fz, Tz, Ty, Tx."""
        self._update()
        return tcp_wrench(self._jac, self._rot, self.est_ext_torque())

    # ------------------------------------------------------------------ commands
    def command(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The command in force: (q target, stiffness, absolute damping)."""
        return self.sim.command()

    def apply(self, q: Sequence[float] | np.ndarray, stiffness: Sequence[float] | np.ndarray,
              damping_abs: Sequence[float] | np.ndarray,
              add_torque: Sequence[float] | np.ndarray | None = None) -> None:
        """Joint-impedance command: target (rad), stiffness (N m/rad), absolute damping
        (N m s/rad), feed-forward torque (N m, held in qfrc_applied until the next command).

        ValueError (nothing changed) for wrong shapes, non-finite values or gains outside the
        simulator's limits.
        """
        tau = np.zeros(N_JOINTS) if add_torque is None else _vector("add_torque", add_torque)
        self.sim.set_command(_vector("q", q), _vector("stiffness", stiffness),
                             _vector("damping", damping_abs))
        self.sim.data.qfrc_applied[self._dadr] = tau

    def hold(self, at_measured: bool = False) -> np.ndarray:
        """The KRC's own setpoint: keep the commanded target (or take the measured position),
        current gains, no feed-forward torque. Returns the target held."""
        target = self.sim.joint_state()[0] if at_measured else self.sim.command()[0]
        self.sim.set_command(target)
        self.sim.data.qfrc_applied[self._dadr] = 0.0
        return target.copy()
