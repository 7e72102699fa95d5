"""Whole-body impulse control (thesis 3.2.1, 5.5): `WbicSolver` maps the robot state, the state
command (Eq. 5.8), the feet command (Eq. 5.31-5.33) and the MPC's forces to leg joint q, qdot, tau
and the refined reaction forces. No Context; the LeafSystem is wbic_system.py.

One tick (`WbicSolver.tick`; `solve` is the same returning a `WbicResult`):
1. pinocchio quantities (wbic_tasks.WholeBodyModel): A (with rotor armature and wheel masses),
   b + g, contact Jacobian J_c of the stance wheels, task Jacobians (kernels around pinocchio);
2. the tasks, body orientation, body position, swing feet (all swing feet are one task: they do not
   overlap), stacked row-wise with their accelerations of Eq. 3.18 (wbic_task_stack.py);
3. kinematic pass, Eq. 3.12/3.13 with N_0 = I - J_c^+ J_c (Eq. 3.16) (wbic_passes.py);
4. A = L L^T (Cholesky), A^-1 = L^-T L^-1 for every dynamically consistent inverse; dynamic pass,
   Eq. 3.14/3.17 with J-bar = A^-1 J^T (J A^-1 J^T)^+;
5. relaxation QP, Eq. 3.19 (wbic_qp.py, OSQP updated in place); on failure the MPC's forces are kept;
6. torques, Eq. 3.20, with the base relaxation recomputed from the dynamics rows so tau_f = 0
   (a Cholesky solve of the 6 x 6 base block).
Steps 2-4 and 6 are kernels (model/jit.py) working in arrays allocated here once; `stack` and
`passes` run steps 2 and 3-4 alone (as `tick` does), for tests of the passes.

Every pseudo-inverse works on the small k x k product G = J W^-1 J^T (k <= 12): its Cholesky inverse
when no eigenvalue can be below `pinv_threshold`^2, else one symmetric eigen-decomposition with those
eigenvalues dropped (wbic_linalg.pinv_t_into).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_drake.config.locomotion_config import WbicConfig
from hybrid_drake.control.wbic_linalg import cholesky_solve_into, spd_inverse_into
from hybrid_drake.control.wbic_passes import Work, dynamic_pass_into, kinematic_pass_into
from hybrid_drake.control.wbic_qp import N_BASE, ReactionForceQp, qp_data_into
from hybrid_drake.control.wbic_task_stack import MAX_TASK_ROWS, stack_tasks
from hybrid_drake.control.wbic_tasks import WholeBodyModel, configuration_into
from hybrid_drake.model.estimated_state import EstimatedState, initial_estimate
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.layout import field_indices
from hybrid_drake.model.plan_ports import COMMAND_SIZE, WBIC_COMMAND_SIZE, WBIC_FORCES, WBIC_Q, WBIC_QD, WBIC_TAU
from hybrid_drake.model.robot_model import RobotModel

E = field_indices(EstimatedState)

OK, QP_FAILED, NON_FINITE = 0, 1, 2  # `WbicSolver.tick` outcomes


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


@kernel
def _all_finite(a: np.ndarray) -> bool:
    for x in a.ravel():
        if not np.isfinite(x):
            return False
    return True


@kernel
def all_finite_inputs(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, e: np.ndarray, f: np.ndarray,
                      g: np.ndarray) -> bool:
    """Every entry of seven vectors finite (the LeafSystem's inputs), without joining them."""
    return (_all_finite(a) and _all_finite(b) and _all_finite(c) and _all_finite(d) and _all_finite(e)
            and _all_finite(f) and _all_finite(g))


@kernel
def wbic_passes(M: np.ndarray, h: np.ndarray, Jc_all: np.ndarray, dc_all: np.ndarray, contact: np.ndarray,
                f_cmd: np.ndarray, T_J: np.ndarray, T_drift: np.ndarray, T_err: np.ndarray, T_vel: np.ndarray,
                T_acc: np.ndarray, bounds: np.ndarray, n_tasks: int, S: np.ndarray, threshold: float,
                N: np.ndarray, Js: np.ndarray, Jpre: np.ndarray, PT: np.ndarray, WJ: np.ndarray, G: np.ndarray,
                Pm: np.ndarray, NP: np.ndarray, r: np.ndarray, t: np.ndarray, L: np.ndarray, X: np.ndarray,
                Ainv: np.ndarray, Jc: np.ndarray, dc: np.ndarray, f: np.ndarray, dq: np.ndarray, qd: np.ndarray,
                qdd: np.ndarray, rhs: np.ndarray) -> int:
    """Steps 3-4 of the module docstring and the right side of Eq. 3.19's equality rows
    rhs = J_cf^T f_cmd - S_f (A qddot_cmd + b + g). Stacks the stance legs' rows into Jc, dc, f (leg
    order). Returns n_c, or -1 when an input is not finite or A is not positive definite."""
    rows = bounds[n_tasks]
    if not (_all_finite(M) and _all_finite(h) and _all_finite(Jc_all) and _all_finite(dc_all)
            and _all_finite(T_J[:rows]) and _all_finite(T_drift[:rows]) and _all_finite(T_err[:rows])
            and _all_finite(T_vel[:rows]) and _all_finite(T_acc[:rows])):
        return -1
    nc = 0
    for i in range(4):
        if contact[i] > 0.5:
            for k in range(3):
                Jc[3 * nc + k] = Jc_all[i, k]
                dc[3 * nc + k] = dc_all[i, k]
                f[3 * nc + k] = f_cmd[i, k]
            nc += 1
    nc3 = 3 * nc
    kinematic_pass_into(Jc[:nc3], T_J, T_err, T_vel, bounds, n_tasks, S, threshold, N, Js, Jpre, PT, WJ, G,
                        Pm, NP, r, t, dq, qd)
    if not spd_inverse_into(M, L, X, Ainv):
        return -1
    dynamic_pass_into(Ainv, Jc[:nc3], dc[:nc3], T_J, T_drift, T_acc, bounds, n_tasks, threshold, N, Js, Jpre,
                      PT, WJ, G, Pm, NP, r, t, qdd)
    _base_residual(M, h, Jc[:nc3], f[:nc3], qdd, rhs)
    return nc


@kernel
def _base_residual(M: np.ndarray, h: np.ndarray, Jc: np.ndarray, f: np.ndarray, qdd: np.ndarray,
                   out: np.ndarray) -> None:
    """J_cf^T f - S_f (A qddot + b + g): the floating-base rows of Eq. 3.11's residual (6,)."""
    n = M.shape[0]
    for r in range(N_BASE):
        s = 0.0
        for a in range(Jc.shape[0]):
            s += Jc[a, r] * f[a]
        d = 0.0
        for j in range(n):
            d += M[r, j] * qdd[j]
        out[r] = s - (d + h[r])


@kernel
def wbic_torques(M: np.ndarray, h: np.ndarray, Jc: np.ndarray, f: np.ndarray, x: np.ndarray, refined: bool,
                 qdd: np.ndarray, q: np.ndarray, dq: np.ndarray, qd: np.ndarray, contact: np.ndarray,
                 iq_leg: np.ndarray, iv_leg: np.ndarray, A6: np.ndarray, L6: np.ndarray, rhs: np.ndarray,
                 delta: np.ndarray, tau: np.ndarray, out: np.ndarray) -> bool:
    """Step 6: f += delta_fr when the QP `refined` them (x = (delta_f, delta_fr)); the base
    relaxation from the dynamics rows themselves, A_ff delta_f = J_cf^T f - S_f (A qdd + b + g)
    (exact whatever the QP's tolerance; in flight it relaxes the base completely); tau of Eq. 3.20,
    A qdd + b + g - J_c^T f. out: wbic_command (plan_ports), leg q_cmd = q + delta_q, qdot_cmd, tau,
    forces (4, 3) in G (zero on swing legs). False when A_ff is not positive definite or out is not
    finite."""
    n = M.shape[0]
    nc3 = Jc.shape[0]
    if refined:
        for a in range(nc3):
            f[a] += x[N_BASE + a]
    _base_residual(M, h, Jc, f, qdd, rhs)
    A6[:, :] = M[:N_BASE, :N_BASE]
    if not cholesky_solve_into(A6, rhs, L6, delta):
        return False
    for r in range(N_BASE):
        qdd[r] += delta[r]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += M[i, j] * qdd[j]
        jf = 0.0
        for a in range(nc3):
            jf += Jc[a, i] * f[a]
        tau[i] = s + h[i] - jf
    for k in range(iq_leg.shape[0]):
        out[WBIC_Q + k] = q[iq_leg[k]] + dq[iv_leg[k]]
        out[WBIC_QD + k] = qd[iv_leg[k]]
        out[WBIC_TAU + k] = tau[iv_leg[k]]
    at = 0
    for i in range(4):
        for k in range(3):
            if contact[i] > 0.5:
                out[WBIC_FORCES + 3 * i + k] = f[at + k]
            else:
                out[WBIC_FORCES + 3 * i + k] = 0.0
        if contact[i] > 0.5:
            at += 3
    return _all_finite(out)


class WbicSolver:
    """Eq. 3.11-3.20 for one robot. Holds only constants and scratch (pinocchio data, the OSQP
    problems per number of contacts, the kernels' arrays, built here once); no state survives a tick."""

    def __init__(self, robot: RobotModel, cfg: WbicConfig):
        self.cfg = cfg
        self.wb = WholeBodyModel(robot)
        nv = self.wb.nv
        # Kinematic-pass column scale (wheel_motion_scale): wheels roll instead of the legs sweeping.
        self.scale = np.ones(nv)
        self.scale[self.wb.v_wheel] = cfg.wheel_motion_scale
        self._qps = {n: ReactionForceQp(n, cfg.mu, cfg.f_max, cfg.qp_eps, cfg.qp_max_iter) for n in range(1, 5)}
        self._gains = {}  # (6, 3) per behaviour: kp, kd of orientation, position, feet (Eq. 3.18)
        for behavior in (0, 1):
            kp_pos = np.array(cfg.kp_position, dtype=float)
            if behavior == 1:
                kp_pos[2] = cfg.kp_position_z_jump
            self._gains[behavior] = np.array([cfg.kp_orientation, cfg.kd_orientation, kp_pos, cfg.kd_position,
                                              cfg.kp_foot, cfg.kd_foot], dtype=float)
        self._weights = {0: (cfg.floating_base_weight, cfg.reaction_force_weight),
                         1: (cfg.floating_base_weight_jump, cfg.reaction_force_weight)}
        rows = MAX_TASK_ROWS
        # The stacked tasks of the tick (wbic_task_stack.stack_tasks): task t is rows bounds[t]:bounds[t + 1].
        self.T = tuple(np.zeros((rows, nv)) if i == 0 else np.zeros(rows) for i in range(5))  # J, drift, err, vel, acc
        self.bounds = np.zeros(4, dtype=np.int64)
        self._Rs = np.zeros((2, 3, 3))
        self._work = Work(nv, rows)
        self._L, self._X, self.Ainv = np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros((nv, nv))
        self.Jc, self._dc, self._f = np.zeros((12, nv)), np.zeros(12), np.zeros(12)
        self.dq, self.qd_cmd, self.qdd, self.tau = (np.zeros(nv) for _ in range(4))
        self._rhs, self._delta = np.zeros(N_BASE), np.zeros(N_BASE)
        self._A6, self._L6 = np.zeros((N_BASE, N_BASE)), np.zeros((N_BASE, N_BASE))
        self._x0 = np.zeros(N_BASE + 12)
        self.out = np.zeros(WBIC_COMMAND_SIZE)
        warm_up((_all_finite, (self.out,)), (all_finite_inputs, (self.out,) * 7))
        # Every kernel once (standing, trot and flight contacts), so no compile lands in a tick.
        wb = self.wb
        est = initial_estimate()
        est[E.z] = robot.params.default_height
        configuration_into(est, np.tile(robot.params.rest_pose, 4).astype(float), np.zeros(12), np.zeros(4),
                           wb._q0, wb.q_leg, wb.v_leg, wb.v_wheel, wb.q, wb.v)
        z43, x_cmd = np.zeros((4, 3)), np.zeros(COMMAND_SIZE)
        for contact in (np.ones(4), np.array([1.0, 0.0, 0.0, 1.0]), np.zeros(4)):
            self.tick(wb.q, wb.v, contact, x_cmd, z43, z43, z43, np.outer(contact, [0.0, 0.0, 30.0]), 0)

    def stack(self, v: np.ndarray, contact: np.ndarray, x_cmd: np.ndarray, feet_p: np.ndarray,
              feet_v: np.ndarray, feet_a: np.ndarray, behavior: int) -> int:
        """Step 2 into `self.T`, `self.bounds` (after `self.wb.update`): body orientation, body
        position and swing-feet tasks in priority order (5.5) with the accelerations of Eq. 3.18.
        Returns the number of tasks."""
        wb = self.wb
        return stack_tasks(wb.R, wb.p_base, wb.w_B, wb.v_G, v, contact, x_cmd, feet_p, feet_v, feet_a,
                           self._gains[behavior], wb._Jf, wb._df, wb._p, self._Rs, *self.T, self.bounds)

    def passes(self, contact: np.ndarray, f_cmd: np.ndarray, n_tasks: int) -> int:
        """Steps 3-4 for the first n_tasks stacked tasks (after `stack`): self.dq, self.qd_cmd
        (Eq. 3.12/3.13), self.qdd (Eq. 3.14/3.17) and Eq. 3.19's right side; the stance rows of J_c in
        self.Jc[:3 n_c]. Returns n_c, or -1 (not finite, or A not positive definite)."""
        wb = self.wb
        return wbic_passes(wb.M, wb.h, wb._Jc, wb._dc, contact, f_cmd, *self.T, self.bounds, n_tasks, self.scale,
                           self.cfg.pinv_threshold, *self._work.args(), self._L, self._X, self.Ainv, self.Jc,
                           self._dc, self._f, self.dq, self.qd_cmd, self.qdd, self._rhs)

    def tick(self, q: np.ndarray, v: np.ndarray, contact: np.ndarray, x_cmd: np.ndarray, feet_p: np.ndarray,
             feet_v: np.ndarray, feet_a: np.ndarray, f_cmd: np.ndarray, behavior: int) -> int:
        """One WBIC tick (Eq. 3.11-3.20) into `self.out` (48: leg q, qdot, tau, forces (4, 3) in G),
        and self.qdd, self.tau (all nv rows of Eq. 3.20). Float64 C-ordered arguments: q, v pinocchio
        vectors; contact (4) > 0.5 in contact; x_cmd (18) Eq. 5.8 in G; feet_p/v/a (4, 3) Eq. 5.31-5.33
        in G; f_cmd (4, 3) the MPC's forces in G; behavior 0 driving-stepping, 1 driving-jumping.
        Returns OK, QP_FAILED (the MPC's forces used unrefined) or NON_FINITE (out not to be used)."""
        wb = self.wb
        wb.update(q, v)
        nc = self.passes(contact, f_cmd, self.stack(v, contact, x_cmd, feet_p, feet_v, feet_a, behavior))
        if nc < 0:
            return NON_FINITE
        Jc, f = self.Jc[:3 * nc], self._f[:3 * nc]
        x, ok = self._x0, True
        if nc:
            qp = self._qps[nc]
            qp.set_weights(*self._weights[behavior])
            qp_data_into(wb.M, Jc, self._rhs, f, *qp.data_args())
            solution = qp.solve_prepared()
            ok = solution is not None
            if ok:
                x = solution
        finite = wbic_torques(wb.M, wb.h, Jc, f, x, nc > 0 and ok, self.qdd, q, self.dq, self.qd_cmd, contact,
                              wb.q_leg, wb.v_leg, self._A6, self._L6, self._rhs, self._delta, self.tau, self.out)
        if not finite:
            return NON_FINITE
        return OK if ok else QP_FAILED

    def solve(self, q: np.ndarray, v: np.ndarray, contact: np.ndarray, x_cmd: np.ndarray, feet_p: np.ndarray,
              feet_v: np.ndarray, feet_a: np.ndarray, f_cmd: np.ndarray, behavior: int = 0) -> WbicResult:
        """`tick` with any array-likes, returning a `WbicResult` (copies). Raises np.linalg.LinAlgError
        when the tick's numbers are not finite (or A not positive definite)."""
        args = [np.ascontiguousarray(a, dtype=float) for a in (q, v, contact, x_cmd, feet_p, feet_v, feet_a, f_cmd)]
        code = self.tick(*args, behavior)
        if code == NON_FINITE:
            raise np.linalg.LinAlgError("WBIC tick not finite (or mass matrix not positive definite)")
        o = self.out
        return WbicResult(o[WBIC_Q:WBIC_QD].copy(), o[WBIC_QD:WBIC_TAU].copy(), o[WBIC_TAU:WBIC_FORCES].copy(),
                          o[WBIC_FORCES:WBIC_COMMAND_SIZE].reshape(4, 3).copy(), code == OK, self.qdd.copy(),
                          self.tau.copy())
