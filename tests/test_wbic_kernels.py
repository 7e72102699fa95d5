"""The WBIC's and the wheel controller's kernels against independent sources: pseudo-inverses against
numpy's SVD and eigh (both branches of the structured solve), log3 and the configuration against
pinocchio, the relaxation QP (Eq. 3.19) against a brute-force active-set enumeration, both passes
(Eq. 3.12-3.17) against a plain numpy transcription, and the wheel controller's kernel against the
numpy functions it replaces (wheel_torques, wheel_rates, stand_hold.limit_command, integrate_wheel)."""

from __future__ import annotations

import itertools
import math
import unittest

import numpy as np
import pinocchio as pin

from hybrid_drake.config.locomotion_config import WbicConfig
from hybrid_drake.control.stand_hold import integrate_wheel, limit_command
from hybrid_drake.control.wbic import WbicSolver, spd_inverse, weighted_pinv
from hybrid_drake.control.wbic_linalg import log3_into
from hybrid_drake.control.wbic_qp import N_BASE, ReactionForceQp
from hybrid_drake.control.wheel_controller import WheelController, wheel_rates, wheel_torques
from hybrid_drake.model import kinematics
from hybrid_drake.model.estimated_state import initial_estimate
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")
THR = 1e-3


def svd_pinv(J: np.ndarray, threshold: float) -> np.ndarray:
    """Moore-Penrose inverse with singular values below threshold dropped (numpy's SVD)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    keep = s > threshold
    return Vt[keep].T @ np.diag(1.0 / s[keep]) @ U[:, keep].T


def dc_pinv(J: np.ndarray, Ainv: np.ndarray, threshold: float) -> np.ndarray:
    """A^-1 J^T (J A^-1 J^T)^+ with numpy's eigh, eigenvalues at or below threshold^2 dropped."""
    lam, V = np.linalg.eigh(J @ Ainv @ J.T)
    keep = lam > threshold ** 2
    return Ainv @ J.T @ V[:, keep] @ np.diag(1.0 / lam[keep]) @ V[:, keep].T


def with_singular_values(rng: np.random.Generator, k: int, n: int, s: np.ndarray) -> np.ndarray:
    U = np.linalg.qr(rng.normal(size=(k, k)))[0]
    V = np.linalg.qr(rng.normal(size=(n, k)))[0]
    return U @ np.diag(s) @ V.T


class PseudoInverseTest(unittest.TestCase):
    def test_both_branches_match_numpy(self):
        """Well conditioned (the Cholesky branch), a singular value below the threshold and one just
        above it (the eigh branch: the trace bound cannot prove it kept) against numpy's SVD."""
        rng = np.random.default_rng(0)
        for s in ([2.0, 1.0, 0.5], [1.0, 0.3, 0.1, 0.05, 0.02, 0.01], [1.0, 0.5, 1e-4], [1.0, 2e-3, 1.5e-3],
                  [1.0, 1.0, 0.0]):
            J = with_singular_values(rng, len(s), 22, np.array(s))
            np.testing.assert_allclose(weighted_pinv(J, None, THR), svd_pinv(J, THR), atol=1e-9, err_msg=str(s))

    def test_dynamically_consistent_inverse_matches_numpy(self):
        rng = np.random.default_rng(1)
        B = rng.normal(size=(22, 22))
        A = B @ B.T + 0.5 * np.eye(22)
        Ainv = np.linalg.inv(A)
        for s in ([1.0, 0.5, 0.2], [1.0, 0.1, 1e-6], [3.0, 1.0, 0.7, 0.2, 0.1, 0.05]):
            J = with_singular_values(rng, len(s), 22, np.array(s))
            np.testing.assert_allclose(weighted_pinv(J, Ainv, THR), dc_pinv(J, Ainv, THR), atol=1e-8)

    def test_spd_inverse(self):
        rng = np.random.default_rng(2)
        B = rng.normal(size=(22, 22))
        A = B @ B.T + np.eye(22)
        inv = spd_inverse(A)
        np.testing.assert_allclose(inv, np.linalg.inv(A), atol=1e-12)
        np.testing.assert_array_equal(inv, inv.T)
        with self.assertRaises(np.linalg.LinAlgError):
            spd_inverse(-A)
        A[3, 3] = np.nan
        with self.assertRaises(np.linalg.LinAlgError):
            spd_inverse(A)


class Log3AndConfigurationTest(unittest.TestCase):
    def test_log3_matches_pinocchio_near_zero_and_pi(self):
        rng = np.random.default_rng(3)
        out, scratch = np.empty(3), np.empty((3, 3))
        for k in range(500):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            theta = (rng.uniform(0, math.pi), rng.uniform(0, 1e-5), math.pi - rng.uniform(0, 1e-5), 0.0)[k % 4]
            R = pin.exp3(theta * axis)
            log3_into(R, scratch, out)
            np.testing.assert_allclose(out, pin.log3(R), atol=1e-12)

    def test_configuration_matches_pinocchio_quaternion(self):
        wb = WbicSolver(ROBOT, WbicConfig()).wb
        rng = np.random.default_rng(4)
        est = initial_estimate()
        est[0:6] = rng.normal(size=6)
        est[6:10] = rng.normal(size=4) * 0.7  # not unit: the configuration normalises it
        est[16:19] = rng.normal(size=3)
        q_leg, qd_leg, rate = rng.normal(size=12), rng.normal(size=12), rng.normal(size=4)
        q, v = wb.configuration(est, q_leg, qd_leg, rate)
        w, x, y, z = est[6:10] / np.linalg.norm(est[6:10])
        R = pin.Quaternion(w, x, y, z).toRotationMatrix()
        np.testing.assert_allclose(q[3:7], [x, y, z, w], atol=1e-15)
        np.testing.assert_allclose(v[0:3], R.T @ est[3:6], atol=1e-14)
        np.testing.assert_array_equal(q[wb.q_leg], q_leg)
        np.testing.assert_array_equal(v[wb.v_wheel], rate)
        wb.update(q, v)  # the base pose the model derives from q is pinocchio's
        np.testing.assert_allclose(wb.R, wb.data.oMi[1].rotation, atol=1e-15)
        np.testing.assert_array_equal(wb.p_base, wb.data.oMi[1].translation)


def brute_force_qp(P: np.ndarray, A_eq: np.ndarray, b_eq: np.ndarray, C: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray) -> np.ndarray:
    """min 1/2 x^T P x s.t. A_eq x = b_eq, lo <= C x <= hi (P positive definite), by enumerating every
    active set: the optimum is the feasible equality-constrained minimiser of least cost."""
    n = P.shape[0]
    choices = [[None] + ([("lo", i)] if lo[i] > -1e29 else []) + ([("hi", i)] if hi[i] < 1e29 else [])
               for i in range(C.shape[0])]
    best, best_cost = None, np.inf
    for active in itertools.product(*choices):
        rows = [C[i] for a in active if a for i in [a[1]]]
        vals = [(lo if a[0] == "lo" else hi)[a[1]] for a in active if a]
        E = np.vstack([A_eq] + rows) if rows else A_eq
        e = np.concatenate([b_eq, vals])
        K = np.block([[P, E.T], [E, np.zeros((len(e), len(e)))]])
        try:
            sol = np.linalg.solve(K, np.concatenate([np.zeros(n), e]))
        except np.linalg.LinAlgError:
            continue
        x = sol[:n]
        if not np.allclose(E @ x, e, atol=1e-9):
            continue
        Cx = C @ x
        if np.all(Cx >= lo - 1e-9) and np.all(Cx <= hi + 1e-9):
            cost = 0.5 * x @ P @ x
            if cost < best_cost:
                best, best_cost = x, cost
    return best


class RelaxationQpTest(unittest.TestCase):
    def test_matches_brute_force_with_active_friction_limits(self):
        """Eq. 3.19 on the robot's own A_ff and J_cf (one and two stance wheels), with MPC forces outside
        the pyramid and above f_max so that bounds are active, against active-set enumeration."""
        solver = WbicSolver(ROBOT, WbicConfig())
        wb, cfg = solver.wb, solver.cfg
        h = ROBOT.params.default_height
        q_leg = kinematics.inverse_kinematics(ROBOT.leg_geometry, ROBOT.default_stance(h))[0].ravel()
        est = initial_estimate()
        est[2] = h
        wb.update(*wb.configuration(est, q_leg, np.zeros(12), np.zeros(4)))
        rng = np.random.default_rng(5)
        for legs, f in (([0], [[30.0, 5.0, 20.0]]), ([0, 3], [[2.0, 30.0, 40.0], [0.0, 0.0, 150.0]]),
                        ([1, 2], [[-20.0, 0.0, 30.0], [5.0, -5.0, 60.0]])):
            nc = len(legs)
            f = np.array(f, dtype=float).ravel()
            Jc = wb.contact_jacobians(legs)[0]
            A_ff, Jcf_T = wb.M[:N_BASE, :N_BASE], Jc[:, :N_BASE].T
            rhs = rng.normal(size=N_BASE) * 5.0
            qp = ReactionForceQp(nc, cfg.mu, cfg.f_max, 1e-9, 20000)
            qp.set_weights(cfg.floating_base_weight, cfg.reaction_force_weight)
            d_f, d_fr, ok = qp.solve(A_ff, Jcf_T, rhs, f)
            self.assertTrue(ok)
            P = np.diag(np.r_[np.full(N_BASE, 2 * cfg.floating_base_weight),
                              np.full(3 * nc, 2 * cfg.reaction_force_weight)])
            C = np.hstack([np.zeros((5 * nc, N_BASE)), qp.W])
            want = brute_force_qp(P, np.hstack([A_ff, -Jcf_T]), rhs, C, qp.w_lo - qp.W @ f, qp.w_hi - qp.W @ f)
            np.testing.assert_allclose(np.r_[d_f, d_fr], want, atol=1e-4, err_msg=str(legs))
            # The solver's own problem (qp_eps 1e-5, reused across calls) lands on the same optimum.
            ours = solver._qps[nc]
            ours.set_weights(cfg.floating_base_weight, cfg.reaction_force_weight)
            d_f, d_fr, ok = ours.solve(A_ff, Jcf_T, rhs, f)
            self.assertTrue(ok)
            np.testing.assert_allclose(np.r_[d_f, d_fr], want, atol=2e-2, err_msg=str(legs))
            refined = (f + d_fr).reshape(nc, 3)
            self.assertTrue(np.all(np.abs(refined[:, :2]) <= cfg.mu * refined[:, 2:] + 1e-4))


def reference_passes(solver: WbicSolver, Jc: np.ndarray, dc: np.ndarray, tasks, Ainv: np.ndarray):
    """Eq. 3.12-3.17 transcribed with numpy (SVD and eigh pseudo-inverses): (delta_q, qdot, qddot)."""
    nv = solver.wb.nv
    S = np.ones(nv)
    S[solver.wb.v_wheel] = solver.cfg.wheel_motion_scale
    N = np.eye(nv) - svd_pinv(Jc * S, THR) @ (Jc * S)
    dq, qd = np.zeros(nv), np.zeros(nv)
    for t in tasks:
        Js = t.J * S
        Jp = svd_pinv(Js @ N, THR)
        dq = dq + Jp @ (t.err - Js @ dq)
        qd = qd + Jp @ (t.vel - Js @ qd)
        N = N - N @ Jp @ (Js @ N)
    Jbar = dc_pinv(Jc, Ainv, THR)
    qdd = Jbar @ -dc
    N = np.eye(nv) - Jbar @ Jc
    for t in tasks:
        Jpre = t.J @ N
        Jbar = dc_pinv(Jpre, Ainv, THR)
        qdd = qdd + Jbar @ (t.acc - t.drift - t.J @ qdd)
        N = N - N @ Jbar @ Jpre
    return S * dq, S * qd, qdd


class PassesTest(unittest.TestCase):
    def test_passes_match_a_numpy_transcription(self):
        solver = WbicSolver(ROBOT, WbicConfig())
        wb = solver.wb
        rng = np.random.default_rng(6)
        h = ROBOT.params.default_height
        q_leg = kinematics.inverse_kinematics(ROBOT.leg_geometry, ROBOT.default_stance(h))[0].ravel()
        for contact in ([1, 0, 0, 1], [1, 1, 1, 1], [0, 1, 1, 1]):
            est = initial_estimate()
            est[2] = h
            est[3:6] = rng.normal(size=3) * 0.3
            est[16:19] = rng.normal(size=3) * 0.3
            q, v = wb.configuration(est, q_leg + rng.normal(size=12) * 0.05, rng.normal(size=12), rng.normal(size=4))
            wb.update(q, v)
            x_cmd = rng.normal(size=18) * 0.1
            x_cmd[5] = h
            feet = rng.normal(size=(3, 4, 3)) * 0.05
            feet[0] += np.array([wb.contact_point(i) for i in range(4)])
            tasks = solver.tasks(v, np.array(contact), x_cmd, *feet, 0)
            stance = [i for i in range(4) if contact[i]]
            Jc, dc = wb.contact_jacobians(stance)
            Ainv = np.linalg.inv(wb.M)
            want = reference_passes(solver, Jc, dc, tasks, Ainv)
            dq, qd = solver.kinematic_pass(Jc, tasks)
            np.testing.assert_allclose(dq, want[0], atol=1e-9)
            np.testing.assert_allclose(qd, want[1], atol=1e-9)
            np.testing.assert_allclose(solver.dynamic_pass(Ainv, Jc, dc, v, tasks), want[2], atol=1e-7)


class WheelKernelTest(unittest.TestCase):
    def test_matches_the_numpy_functions_on_random_and_non_finite_inputs(self):
        wc = WheelController(ROBOT, 3, 500.0)
        geom = ROBOT.leg_geometry
        rng = np.random.default_rng(7)
        for k in range(300):
            cmd = rng.normal(size=48) * np.r_[np.ones(24), np.full(12, 30.0), np.full(12, 50.0)]
            v_feet, est, q_leg = rng.normal(size=12) * 2, rng.normal(size=31), rng.normal(size=12)
            wheel_q = rng.normal(size=4) * 10
            meas = wheel_q + rng.normal(size=4) * 0.3
            if k % 7 == 0:
                est[6:10] = np.nan
            if k % 5 == 0:
                est[10] = (np.nan, np.inf, -np.inf)[k % 3]
            if k % 11 == 0:
                q_leg[0], cmd[5], cmd[30] = np.nan, np.nan, np.inf
            if k % 13 == 0:
                meas[1] = np.nan
            quat = est[6:10]
            R = pin.Quaternion(*(quat / np.linalg.norm(quat))).toRotationMatrix() if np.all(np.isfinite(quat)) \
                else np.eye(3)
            roll = float(np.nan_to_num(est[10]))
            q1 = np.where(np.isfinite(q_leg[0::3]), q_leg[0::3], 0.0)
            rate = wheel_rates(geom, R, v_feet.reshape(4, 3), q1, roll)
            tau_w = wheel_torques(geom, R, cmd[36:48].reshape(4, 3), q1, roll) + wc._damping * rate
            q_all = np.c_[cmd[0:12].reshape(4, 3), wheel_q].ravel()
            v_all = np.c_[cmd[12:24].reshape(4, 3), rate].ravel()
            t_all = np.c_[cmd[24:36].reshape(4, 3), tau_w].ravel()
            want_d, want_t, _ = limit_command(np.r_[q_all, v_all], t_all, wc._q_lo, wc._q_hi, wc._v_max, wc._tau_max,
                                              wc._q_safe)
            want_q = integrate_wheel(wheel_q, want_d[16 + 3::4], meas, wc._dt, wc._limit)
            want_d[3:16:4] = want_q
            desired, tau, new_q = wc.command(cmd, v_feet, est, q_leg, wheel_q, meas)
            np.testing.assert_allclose(desired, want_d, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(tau, want_t, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(new_q, want_q, rtol=1e-12, atol=1e-12)


if __name__ == "__main__":
    unittest.main()
