"""Whole-body impulse control (thesis 3.2.1, 5.5) as plain numpy: `WbicSolver.solve` maps the robot
state, the state command (Eq. 5.8), the feet command (Eq. 5.31-5.33) and the MPC's forces to leg
joint q, qdot, tau and the refined reaction forces. No Context; the LeafSystem is wbic_system.py.

One tick:
1. pinocchio quantities (wbic_tasks.WholeBodyModel): A (with rotor armature and wheel masses),
   b + g, contact Jacobian J_c of the stance wheels, task Jacobians;
2. A = L L^T once (Cholesky); A^-1 from it, used by every dynamically consistent inverse;
3. kinematic pass, Eq. 3.12/3.13 with N_0 = I - J_c^+ J_c (Eq. 3.16) and the tasks body
   orientation, body position, swing feet (all swing feet are one task: they do not overlap);
4. dynamic pass, Eq. 3.14/3.17 with J-bar = A^-1 J^T (J A^-1 J^T)^+, task accelerations Eq. 3.18;
5. relaxation QP, Eq. 3.19 (wbic_qp.py); on failure the MPC's forces are kept unrefined;
6. torques, Eq. 3.20, with the base relaxation recomputed from the dynamics rows so tau_f = 0.

Every pseudo-inverse is one symmetric eigen-decomposition of the small k x k product
J W J^T (k <= 12), thresholded at `pinv_threshold` on the singular values of J.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from hybrid_drake.config.locomotion_config import WbicConfig
from hybrid_drake.control.wbic_qp import N_BASE, ReactionForceQp
from hybrid_drake.control.wbic_tasks import WholeBodyModel, euler_to_angular, rotation_from_rpy
from hybrid_drake.model.robot_model import RobotModel

_LOWER: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # strict lower-triangle indices per size


def spd_inverse(A: np.ndarray) -> np.ndarray:
    """A^-1 of a symmetric positive definite matrix from its Cholesky factor (LAPACK potrf/potri).
    Raises np.linalg.LinAlgError when A is not positive definite."""
    c, info = lapack.dpotrf(A.T)  # A symmetric: A.T is the Fortran-ordered view, no copy
    if info != 0:
        raise np.linalg.LinAlgError(f"mass matrix not positive definite (potrf info {info})")
    inv, info = lapack.dpotri(c, overwrite_c=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"potri info {info}")
    n = inv.shape[0]
    lower = _LOWER.get(n) or _LOWER.setdefault(n, np.tril_indices(n, -1))
    inv[lower] = inv.T[lower]
    return inv


def weighted_pinv(J: np.ndarray, Winv: np.ndarray | None, threshold: float) -> np.ndarray:
    """W^-1 J^T (J W^-1 J^T)^+ with singular values of J (sqrt of the eigenvalues) below
    `threshold` dropped: the SVD-based pseudo-inverse for W = I (Eq. 3.12), the dynamically
    consistent inverse J-bar for W = A (Eq. 3.14). One eigh of a k x k matrix, no SVD of k x n."""
    WJt = J.T if Winv is None else Winv @ J.T
    lam, V, _ = lapack.dsyevd(J @ WJt)  # LAPACK directly: np.linalg.eigh's wrapper costs 3x the work
    keep = lam > threshold * threshold
    Vk = V[:, keep]
    return WJt @ (Vk / lam[keep]) @ Vk.T


@dataclass
class WbicResult:
    """q_leg, qd_leg, tau_leg: (12,) leg-major FR, FL, HR, HL x (abad, hip, knee); forces (4, 3) in G
    (zero on swing legs); qp_ok False when Eq. 3.19 failed and the MPC's forces were used;
    qdd: the generalized acceleration of Eq. 3.20 (pinocchio's v order); tau: all nv rows of Eq. 3.20."""

    q_leg: np.ndarray
    qd_leg: np.ndarray
    tau_leg: np.ndarray
    forces: np.ndarray
    qp_ok: bool
    qdd: np.ndarray
    tau: np.ndarray


@dataclass
class Task:
    """One task of Eq. 3.12-3.14: Jacobian (k, nv), drift J_dot v (k,), position error e (k,),
    desired velocity (k,) and commanded acceleration of Eq. 3.18 (k,)."""

    J: np.ndarray
    drift: np.ndarray
    err: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


class WbicSolver:
    """Eq. 3.11-3.20 for one robot. Holds only constants and scratch (pinocchio data, the OSQP
    problems per number of contacts, built here once); no state survives a `solve`."""

    def __init__(self, robot: RobotModel, cfg: WbicConfig):
        self.cfg = cfg
        self.wb = WholeBodyModel(robot)
        nv = self.wb.nv
        self._eye = np.eye(nv)
        # Kinematic-pass column scale (wheel_motion_scale): wheels roll instead of the legs sweeping.
        self._scale = np.ones(nv)
        self._scale[self.wb.v_wheel] = cfg.wheel_motion_scale
        self._qps = {n: ReactionForceQp(n, cfg.mu, cfg.f_max, cfg.qp_eps, cfg.qp_max_iter) for n in range(1, 5)}
        self._gains = {}
        for behavior in (0, 1):
            kp_pos = np.array(cfg.kp_position, dtype=float)
            if behavior == 1:
                kp_pos[2] = cfg.kp_position_z_jump
            self._gains[behavior] = (np.array(cfg.kp_orientation), np.array(cfg.kd_orientation), kp_pos,
                                     np.array(cfg.kd_position), np.array(cfg.kp_foot), np.array(cfg.kd_foot))
        self._weights = {0: (cfg.floating_base_weight, cfg.reaction_force_weight),
                         1: (cfg.floating_base_weight_jump, cfg.reaction_force_weight)}

    def tasks(self, v: np.ndarray, contact: np.ndarray, x_cmd: np.ndarray, feet_p: np.ndarray,
              feet_v: np.ndarray, feet_a: np.ndarray, behavior: int) -> list[Task]:
        """Body orientation, body position and swing-feet tasks in priority order (5.5), with the
        accelerations of Eq. 3.18. Call after `self.wb.update`."""
        wb = self.wb
        kp_o, kd_o, kp_p, kd_p, kp_f, kd_f = self._gains[behavior]
        w_des, wd_des = euler_to_angular(x_cmd[0:3], x_cmd[6:9], x_cmd[12:15])
        e_o = pin.log3(rotation_from_rpy(x_cmd[0:3]) @ wb.R.T)  # rotation error in G
        J_o = wb.orientation_jacobian()
        out = [Task(J_o, np.zeros(3), e_o, w_des, wd_des + kp_o * e_o + kd_o * (w_des - wb.w_B))]
        J_p, d_p = wb.position_jacobian(v)
        e_p = x_cmd[3:6] - wb.p_base
        out.append(Task(J_p, d_p, e_p, x_cmd[9:12], x_cmd[15:18] + kp_p * e_p + kd_p * (x_cmd[9:12] - wb.v_G)))
        swing = [i for i in range(4) if not contact[i]]
        if swing:  # all swing feet in one task, stacked leg by leg
            J, d = wb.foot_jacobians(swing)
            e = feet_p[swing] - wb.contact_points(swing)
            vel = feet_v[swing]
            acc = feet_a[swing] + kp_f * e + kd_f * (vel - wb.foot_velocities(swing, v))
            out.append(Task(J, d, e.ravel(), vel.ravel(), acc.ravel()))
        return out

    def kinematic_pass(self, Jc: np.ndarray | None, tasks: list[Task]) -> tuple[np.ndarray, np.ndarray]:
        """(delta_q, qdot_cmd) of Eq. 3.12/3.13 from N_0 = I - J_c^+ J_c (Eq. 3.15-3.17), in the
        coordinates scaled by `wheel_motion_scale` (qdot = S z): a weighted minimum-norm solution."""
        S, thr = self._scale, self.cfg.pinv_threshold
        N = self._eye.copy()
        if Jc is not None:
            Jcs = Jc * S
            N -= weighted_pinv(Jcs, None, thr) @ Jcs
        dq = np.zeros_like(S)
        qd = np.zeros_like(S)
        for t in tasks:
            Js = t.J * S
            Jpre = Js @ N
            Jpinv = weighted_pinv(Jpre, None, thr)
            dq += Jpinv @ (t.err - Js @ dq)
            qd += Jpinv @ (t.vel - Js @ qd)
            N -= (N @ Jpinv) @ Jpre
        return S * dq, S * qd

    def dynamic_pass(self, Ainv: np.ndarray, Jc: np.ndarray | None, dc: np.ndarray | None,
                     v: np.ndarray, tasks: list[Task]) -> np.ndarray:
        """qddot_cmd of Eq. 3.14/3.17 with dynamically consistent inverses (A^-1 from Cholesky)."""
        thr = self.cfg.pinv_threshold
        N = self._eye.copy()
        qdd = np.zeros(self.wb.nv)
        if Jc is not None:
            Jbar = weighted_pinv(Jc, Ainv, thr)
            qdd = Jbar @ -dc
            N -= Jbar @ Jc
        for t in tasks:
            Jpre = t.J @ N
            Jbar = weighted_pinv(Jpre, Ainv, thr)
            qdd += Jbar @ (t.acc - t.drift - t.J @ qdd)
            N -= (N @ Jbar) @ Jpre
        return qdd

    def solve(self, q: np.ndarray, v: np.ndarray, contact: np.ndarray, x_cmd: np.ndarray, feet_p: np.ndarray,
              feet_v: np.ndarray, feet_a: np.ndarray, f_cmd: np.ndarray, behavior: int = 0) -> WbicResult:
        """One WBIC tick (Eq. 3.11-3.20). q, v: pinocchio vectors (`WholeBodyModel.configuration`);
        contact (4): planned contact now; x_cmd (18): Eq. 5.8 in G; feet_p/v/a (4, 3): Eq. 5.31-5.33
        in G; f_cmd (4, 3): the MPC's forces in G; behavior 0 driving-stepping, 1 driving-jumping."""
        wb = self.wb
        wb.update(q, v)
        stance = [i for i in range(4) if contact[i]]
        nc = len(stance)
        Jc = dc = None
        if nc:
            Jc, dc = wb.contact_jacobians(stance)
        tasks = self.tasks(v, contact, x_cmd, feet_p, feet_v, feet_a, behavior)
        dq, qd_cmd = self.kinematic_pass(Jc, tasks)
        A, h = wb.M, wb.h
        Ainv = spd_inverse(A)
        qdd = self.dynamic_pass(Ainv, Jc, dc, v, tasks)
        # Eq. 3.19: the floating-base rows of Eq. 3.11 with relaxations.
        f = np.zeros(3 * nc)
        if nc:
            f = np.asarray(f_cmd, dtype=float)[stance].ravel()
        Jcf_T = Jc[:, :N_BASE].T if nc else np.zeros((N_BASE, 0))
        rhs = Jcf_T @ f - (A[:N_BASE] @ qdd + h[:N_BASE])
        ok = True
        if nc:
            qp = self._qps[nc]
            qp.set_weights(*self._weights[behavior])
            _, dfr, ok = qp.solve(A[:N_BASE, :N_BASE], Jcf_T, rhs, f)
            f = f + dfr
        # Base relaxation from the dynamics rows themselves (exact, whatever the QP's tolerance):
        # A_ff delta_f = J_cf^T f - S_f (A qdd + b + g); in flight this relaxes the base completely.
        rhs = Jcf_T @ f - (A[:N_BASE] @ qdd + h[:N_BASE])
        qdd = qdd.copy()
        qdd[:N_BASE] += np.linalg.solve(A[:N_BASE, :N_BASE], rhs)
        tau = A @ qdd + h - (Jc.T @ f if nc else 0.0)  # Eq. 3.20
        forces = np.zeros((4, 3))
        if nc:
            forces[stance] = f.reshape(nc, 3)
        lv, lq = wb.v_leg, wb.q_leg
        return WbicResult(q[lq] + dq[lv], qd_cmd[lv], tau[lv], forces, ok, qdd, tau)
