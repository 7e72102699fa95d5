"""The WBIC's and the wheel controller's kernels against independent sources: pseudo-inverses against
numpy's pinv (both branches of the structured solve; the dynamically consistent one through the
Cholesky factor of A, and as the minimum kinetic-energy solution), log3, the Euler rates and the
configuration against pinocchio and finite differences, the relaxation QP (Eq. 3.19) against a
brute-force active-set enumeration, both passes (Eq. 3.12-3.17) against the weighted least-squares
closed form of the whole stack (which the prioritised passes equal when every task can be met), a
tick's torques against pinocchio's inverse dynamics (Eq. 3.20, the floating base balanced), and the
wheel controller's kernel on invariants (finite, within limits, the integrator's anti-windup)."""

from __future__ import annotations

import itertools
import math
import unittest

import numpy as np
import pinocchio as pin

from hybrid_drake.config.locomotion_config import WbicConfig
from hybrid_drake.control.wbic import OK, WbicSolver
from hybrid_drake.control.wbic_linalg import log3_into, pinv_t_into, spd_inverse_into
from hybrid_drake.control.wbic_qp import N_BASE, ReactionForceQp
from hybrid_drake.control.wbic_task_stack import euler_to_angular_into
from hybrid_drake.control.wheel_controller import WheelController
from hybrid_drake.model import kinematics
from hybrid_drake.model.estimated_state import (
    ANGULAR_VELOCITY_B,
    ESTIMATE_SIZE,
    POSITION,
    QUATERNION,
    RPY,
    VELOCITY,
    initial_estimate,
)
from hybrid_drake.model.plan_ports import CMD_P, COMMAND_SIZE, WBIC_COMMAND_SIZE, WBIC_FORCES, WBIC_Q, WBIC_QD, WBIC_TAU
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import rotation_rpy

ROBOT = RobotModel.load("wheeled_mini_cheetah")
THR = 1e-3
Z = POSITION.start + 2


def pinv(J: np.ndarray, Ainv: np.ndarray | None = None, threshold: float = THR) -> np.ndarray:
    """The kernel `pinv_t_into` on fresh scratch: J^+ (Ainv None) or A^-1 J^T (J A^-1 J^T)^+."""
    J = np.ascontiguousarray(J, dtype=float)
    k, n = J.shape
    W = np.eye(n) if Ainv is None else np.ascontiguousarray(Ainv, dtype=float)
    PT = np.empty((k, n))
    pinv_t_into(J, W, Ainv is not None, threshold, np.empty((k, n)), np.empty((3, k, k)), PT)
    return PT.T


def numpy_pinv(J: np.ndarray, threshold: float) -> np.ndarray:
    """numpy's Moore-Penrose inverse with singular values at or below an absolute threshold dropped."""
    s_max = np.linalg.norm(J, 2)
    return np.linalg.pinv(J, rtol=threshold / s_max) if s_max > 0 else np.zeros(J.T.shape)


def with_singular_values(rng: np.random.Generator, k: int, n: int, s: np.ndarray) -> np.ndarray:
    U = np.linalg.qr(rng.normal(size=(k, k)))[0]
    V = np.linalg.qr(rng.normal(size=(n, k)))[0]
    return U @ np.diag(s) @ V.T


def spd(rng: np.random.Generator, n: int) -> np.ndarray:
    B = rng.normal(size=(n, n))
    return B @ B.T + 0.5 * np.eye(n)


def standing_config(wb, rng: np.random.Generator | None = None):
    """pinocchio (q, v) standing at the default height; perturbed and moving with an rng."""
    h = ROBOT.params.default_height
    q_leg = kinematics.inverse_kinematics(ROBOT.leg_geometry, ROBOT.default_stance(h))[0].ravel()
    est = initial_estimate()
    est[Z] = h
    if rng is None:
        return wb.configuration(est, q_leg, np.zeros(12), np.zeros(4))
    est[VELOCITY] = rng.normal(size=3) * 0.3
    est[ANGULAR_VELOCITY_B] = rng.normal(size=3) * 0.3
    return wb.configuration(est, q_leg + rng.normal(size=12) * 0.05, rng.normal(size=12), rng.normal(size=4))


class PseudoInverseTest(unittest.TestCase):
    def test_both_branches_are_numpys_pinv(self):
        """Well conditioned (the Cholesky branch), a singular value below the threshold and some just
        above it (the eigh branch: the trace bound cannot prove them kept), a rank-deficient J."""
        rng = np.random.default_rng(0)
        for s in ([2.0, 1.0, 0.5], [1.0, 0.3, 0.1, 0.05, 0.02, 0.01], [1.0, 0.5, 1e-4], [1.0, 2e-3, 1.5e-3],
                  [1.0, 1.0, 0.0]):
            J = with_singular_values(rng, len(s), 22, np.array(s))
            np.testing.assert_allclose(pinv(J), numpy_pinv(J, THR), atol=1e-9, err_msg=str(s))

    def test_dynamically_consistent_inverse_through_the_cholesky_factor(self):
        """A = L L^T: A^-1 J^T (J A^-1 J^T)^+ = L^-T (J L^-T)^+, the threshold on J L^-T's singular values."""
        rng = np.random.default_rng(1)
        A = spd(rng, 22)
        Linv_T = np.linalg.inv(np.linalg.cholesky(A)).T
        for s in ([1.0, 0.5, 0.2], [1.0, 0.1, 1e-6], [3.0, 1.0, 0.7, 0.2, 0.1, 0.05]):
            J = with_singular_values(rng, len(s), 22, np.array(s))
            want = Linv_T @ numpy_pinv(J @ Linv_T, THR)
            np.testing.assert_allclose(pinv(J, np.linalg.inv(A)), want, atol=1e-8, err_msg=str(s))

    def test_dynamically_consistent_inverse_is_the_minimum_kinetic_energy_solution(self):
        """For the robot's own A and J_c: x = J-bar b minimises x^T A x subject to J_c x = b (a KKT
        solve), J_c J-bar = I, and the null-space projector does not couple into J_c through A^-1."""
        solver = WbicSolver(ROBOT, WbicConfig())
        wb = solver.wb
        rng = np.random.default_rng(2)
        wb.update(*standing_config(wb, rng))
        Jc = np.vstack([wb.contact_jacobian(i)[0] for i in range(4)])
        A, Ainv = wb.M, np.linalg.inv(wb.M)
        Jbar = pinv(Jc, Ainv)
        b = rng.normal(size=12)
        K = np.block([[A, Jc.T], [Jc, np.zeros((12, 12))]])
        want = np.linalg.solve(K, np.r_[np.zeros(wb.nv), b])[:wb.nv]
        np.testing.assert_allclose(Jbar @ b, want, atol=1e-9)
        np.testing.assert_allclose(Jc @ Jbar, np.eye(12), atol=1e-9)
        np.testing.assert_allclose((np.eye(wb.nv) - Jbar @ Jc) @ Ainv @ Jc.T, 0.0, atol=1e-9)
        np.testing.assert_allclose(Jc @ pinv(Jc), np.eye(12), atol=1e-9)

    def test_spd_inverse(self):
        rng = np.random.default_rng(2)
        A = spd(rng, 22) + np.eye(22)
        L, X, inv = (np.empty((22, 22)) for _ in range(3))
        self.assertTrue(spd_inverse_into(A, L, X, inv))
        np.testing.assert_allclose(inv, np.linalg.inv(A), atol=1e-12)
        np.testing.assert_array_equal(inv, inv.T)
        self.assertFalse(spd_inverse_into(-A, L, X, inv))
        A[3, 3] = np.nan
        self.assertFalse(spd_inverse_into(A, L, X, inv))


class Log3EulerAndConfigurationTest(unittest.TestCase):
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

    def test_euler_rates_give_the_angular_velocity_and_acceleration_in_g(self):
        """omega (in G) with [omega]x = R_dot R^T, and omega_dot, by central differences of
        rotation_rpy (Eq. 4.1) along theta(t) = theta + theta_dot t + theta_ddot t^2 / 2."""
        rng = np.random.default_rng(9)
        h = 1e-5
        w, wd, w_p, w_m, scratch = (np.empty(3) for _ in range(5))
        for _ in range(50):
            th, thd, thdd = rng.uniform(-1.2, 1.2, 3), rng.normal(size=3), rng.normal(size=3)
            (th_p, thd_p), (th_m, thd_m) = ((th + thd * t + 0.5 * thdd * t * t, thd + thdd * t) for t in (h, -h))
            euler_to_angular_into(th, thd, thdd, w, wd)
            R_dot = (rotation_rpy(th_p) - rotation_rpy(th_m)) / (2 * h)
            skew = R_dot @ rotation_rpy(th).T
            np.testing.assert_allclose(w, [skew[2, 1], skew[0, 2], skew[1, 0]], atol=1e-8)
            euler_to_angular_into(th_p, thd_p, thdd, w_p, scratch)
            euler_to_angular_into(th_m, thd_m, thdd, w_m, scratch)
            np.testing.assert_allclose(wd, (w_p - w_m) / (2 * h), atol=1e-7)

    def test_configuration_matches_pinocchio_quaternion(self):
        wb = WbicSolver(ROBOT, WbicConfig()).wb
        rng = np.random.default_rng(4)
        est = initial_estimate()
        est[POSITION] = rng.normal(size=3)
        est[VELOCITY] = rng.normal(size=3)
        est[QUATERNION] = rng.normal(size=4) * 0.7  # not unit: the configuration normalises it
        est[ANGULAR_VELOCITY_B] = rng.normal(size=3)
        q_leg, qd_leg, rate = rng.normal(size=12), rng.normal(size=12), rng.normal(size=4)
        q, v = wb.configuration(est, q_leg, qd_leg, rate)
        w, x, y, z = est[QUATERNION] / np.linalg.norm(est[QUATERNION])
        R = pin.Quaternion(w, x, y, z).toRotationMatrix()
        np.testing.assert_allclose(q[3:7], [x, y, z, w], atol=1e-15)
        np.testing.assert_allclose(v[0:3], R.T @ est[VELOCITY], atol=1e-14)
        np.testing.assert_array_equal(v[3:6], est[ANGULAR_VELOCITY_B])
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
        wb.update(*standing_config(wb))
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


CONTACTS = ([1, 0, 0, 1], [1, 1, 1, 1], [0, 1, 1, 1], [0, 0, 0, 0])


def random_tick(solver: WbicSolver, rng: np.random.Generator, contact) -> tuple:
    """A perturbed, moving standing configuration with random commands, after `wb.update`:
    (q, v, contact, x_cmd, feet (3, 4, 3), f_cmd (4, 3))."""
    wb = solver.wb
    q, v = standing_config(wb, rng)
    wb.update(q, v)
    x_cmd = rng.normal(size=COMMAND_SIZE) * 0.1
    x_cmd[CMD_P + 2] = ROBOT.params.default_height
    feet = rng.normal(size=(3, 4, 3)) * 0.05
    feet[0] += np.array([wb.contact_point(i) for i in range(4)])
    contact = np.array(contact, dtype=float)
    f_cmd = np.outer(contact, [0.0, 0.0, ROBOT.total_mass * 9.81 / max(contact.sum(), 1.0)])
    return q, v, contact, x_cmd, feet, f_cmd


class PassesTest(unittest.TestCase):
    def test_passes_are_the_weighted_least_squares_solution_of_the_whole_stack(self):
        """Every task can be met here (the stacked rows have full rank, all singular values well above
        the threshold), so the prioritised passes give the minimum-norm solution of the whole stack:
        Eq. 3.12/3.13 the minimum |S^-1 delta_q| with J_c delta_q = 0 and J delta_q = e (and likewise
        qdot), Eq. 3.14/3.17 the minimum qddot^T A qddot with J_c qddot = -J_c_dot v and
        J qddot = a_cmd - J_dot v (a KKT solve)."""
        solver = WbicSolver(ROBOT, WbicConfig())
        wb, S = solver.wb, solver.scale
        rng = np.random.default_rng(6)
        for contact in CONTACTS:
            q, v, contact, x_cmd, feet, f_cmd = random_tick(solver, rng, contact)
            n_tasks = solver.stack(v, contact, x_cmd, *feet, 0)
            self.assertEqual(n_tasks, 2 if contact.all() else 3)
            nc = solver.passes(contact, f_cmd, n_tasks)
            self.assertEqual(nc, int(contact.sum()))
            rows = solver.bounds[n_tasks]
            J, drift, err, vel, acc = (a[:rows] for a in solver.T)
            Jc, dc = wb.contact_jacobians([i for i in range(4) if contact[i]])
            np.testing.assert_array_equal(solver.Jc[:3 * nc], Jc)
            C = np.vstack([Jc, J])
            self.assertGreater(np.linalg.svd(C * S, compute_uv=False).min(), 10 * THR)
            kin = np.linalg.pinv(C * S)
            np.testing.assert_allclose(solver.dq, S * (kin @ np.r_[np.zeros(3 * nc), err]), atol=1e-9)
            np.testing.assert_allclose(solver.qd_cmd, S * (kin @ np.r_[np.zeros(3 * nc), vel]), atol=1e-9)
            m = C.shape[0]
            K = np.block([[wb.M, C.T], [C, np.zeros((m, m))]])
            qdd = np.linalg.solve(K, np.r_[np.zeros(wb.nv), -dc, acc - drift])[:wb.nv]
            np.testing.assert_allclose(solver.qdd, qdd, atol=1e-7 * max(1.0, np.abs(qdd).max()))
            # ... so the contact constraint J_c qddot + J_c_dot v = 0 and every task hold.
            np.testing.assert_allclose(Jc @ solver.qdd + dc, 0.0, atol=1e-8)
            np.testing.assert_allclose(J @ solver.qdd + drift, acc, atol=1e-7)
            np.testing.assert_allclose(Jc @ solver.dq, 0.0, atol=1e-10)


class TickTest(unittest.TestCase):
    def test_torques_are_pinocchios_inverse_dynamics_with_the_base_balanced(self):
        """Eq. 3.20 against pinocchio's RNEA (independent of the CRBA mass matrix and the bias terms the
        WBIC uses): tau = ID(q, v, qddot) - J_c^T f, zero on the floating base (the relaxation of
        Eq. 3.19 makes the base rows hold), the refined forces zero on swing legs and inside the
        friction pyramid, and the legs' torques within the motors' limits."""
        solver = WbicSolver(ROBOT, WbicConfig())
        wb, cfg = solver.wb, solver.cfg
        data = wb.model.createData()
        rng = np.random.default_rng(7)
        for contact in CONTACTS:
            q, v, contact, x_cmd, feet, f_cmd = random_tick(solver, rng, contact)
            code = solver.tick(q, v, contact, x_cmd, feet[0], feet[1], feet[2], f_cmd, 0)
            self.assertEqual(code, OK)
            wb.update(q, v)
            forces = solver.out[WBIC_FORCES:WBIC_COMMAND_SIZE].reshape(4, 3)
            Jc = np.vstack([wb.contact_jacobian(i)[0] for i in range(4)])
            tau = pin.rnea(wb.model, data, q, v, solver.qdd) - Jc.T @ forces.ravel()
            np.testing.assert_allclose(solver.tau, tau, atol=1e-8)
            np.testing.assert_allclose(tau[:N_BASE], 0.0, atol=1e-8)
            np.testing.assert_array_equal(forces[contact == 0.0], 0.0)
            fx, fy, fz = forces[contact == 1.0].T
            self.assertTrue(np.all((np.abs(fx) <= cfg.mu * fz + 1e-2) & (np.abs(fy) <= cfg.mu * fz + 1e-2)))
            np.testing.assert_array_equal(solver.out[WBIC_Q:WBIC_Q + 12], q[wb.q_leg] + solver.dq[wb.v_leg])
            leg_limits = ROBOT.effort_limits.reshape(4, 4)[:, :3].ravel()
            self.assertTrue(np.all(np.abs(tau[wb.v_leg]) <= leg_limits), tau[wb.v_leg])


class WheelKernelTest(unittest.TestCase):
    def test_invariants_on_random_and_non_finite_inputs(self):
        """Whatever comes in, the command is finite and within the limits; finite leg entries within
        the limits pass through from the WBIC, non-finite ones become the safe pose, zero rate and
        torque; the desired wheel angle is the integral of the sent rate, or within the integrator
        limit of a finite measured angle (the anti-windup)."""
        wc = WheelController(ROBOT, 3, 500.0)
        rng = np.random.default_rng(7)
        leg = np.ones(N_JOINTS, dtype=bool)
        leg[3::4] = False
        for k in range(300):
            cmd = rng.normal(size=WBIC_COMMAND_SIZE) * np.r_[np.ones(24), np.full(12, 30.0), np.full(12, 50.0)]
            v_feet, est, q_leg = rng.normal(size=12) * 2, rng.normal(size=ESTIMATE_SIZE), rng.normal(size=12)
            wheel_q = rng.normal(size=4) * 10
            meas = wheel_q + rng.normal(size=4) * 0.3
            if k % 7 == 0:
                est[QUATERNION] = np.nan
            if k % 5 == 0:
                est[RPY.start] = (np.nan, np.inf, -np.inf)[k % 3]  # roll
            if k % 11 == 0:
                q_leg[0], cmd[5], cmd[30] = np.nan, np.nan, np.inf
            if k % 13 == 0:
                meas[1] = np.nan
            desired, tau, new_q = wc.command(cmd, v_feet, est, q_leg, wheel_q, meas)
            q_d, v_d = desired[:N_JOINTS], desired[N_JOINTS:]
            self.assertTrue(np.all(np.isfinite(desired)) and np.all(np.isfinite(tau)), k)
            self.assertTrue(np.all((q_d >= wc._q_lo) & (q_d <= wc._q_hi)), k)
            self.assertTrue(np.all(np.abs(v_d) <= wc._v_max) and np.all(np.abs(tau) <= wc._tau_max), k)
            q_in, v_in, t_in = (cmd[at:at + 12] for at in (WBIC_Q, WBIC_QD, WBIC_TAU))
            q_want = np.where(np.isfinite(q_in), np.clip(q_in, wc._q_lo[leg], wc._q_hi[leg]), wc._q_safe[leg])
            np.testing.assert_array_equal(q_d[leg], q_want)
            np.testing.assert_array_equal(v_d[leg], np.clip(np.nan_to_num(v_in, nan=0.0, posinf=0.0, neginf=0.0),
                                                            -wc._v_max[leg], wc._v_max[leg]))
            np.testing.assert_array_equal(tau[leg], np.clip(np.nan_to_num(t_in, nan=0.0, posinf=0.0, neginf=0.0),
                                                            -wc._tau_max[leg], wc._tau_max[leg]))
            np.testing.assert_array_equal(q_d[3::4], new_q)
            free = wheel_q + v_d[3::4] * wc._dt
            for i in range(4):
                if np.isfinite(meas[i]) and abs(free[i] - meas[i]) > wc._limit:
                    self.assertAlmostEqual(abs(new_q[i] - meas[i]), wc._limit, places=9)
                else:
                    self.assertEqual(new_q[i], free[i])


if __name__ == "__main__":
    unittest.main()
