"""The MPC's kernels (control/mpc_kernels.py) against independent references: the whole-body model
of 5.4.1 against pinocchio's own algorithms (crba, centerOfMass, ccrba) and forward kinematics, the
continuous dynamics against finite differences of the rigid-body equations 5.41-5.46, the zero-order
hold against scipy's matrix exponential, the condensed prediction against rolling the discrete
dynamics forward step by step, and the QP cost against the tracking cost evaluated directly."""

from __future__ import annotations

import unittest

import numpy as np
import pinocchio as pin
import scipy.linalg

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control import mpc_kernels as mk
from hybrid_drake.control.mpc import MpcSolver
from hybrid_drake.control.mpc_whole_body import WholeBodyKernel
from hybrid_drake.model import kinematics as kin
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")
N, DT, HEIGHT = 10, 0.04, 0.3


def random_plan(rng: np.random.Generator, n: int = N):
    """x0, X_ref, P_ref (feet in R about the default stance, tilted body) and a random S_ref."""
    theta = rng.uniform(-0.3, 0.3, (n, 3))
    feet_B = ROBOT.default_stance(HEIGHT) + ROBOT.leg_geometry.hip_offsets
    feet_B = feet_B[None] + rng.uniform(-0.06, 0.06, (n, 4, 3))
    p_ref = np.einsum("nij,nlj->nli", np.array([pin.rpy.rpyToMatrix(t) for t in theta]), feet_B)
    x_ref = np.zeros((n, 12))
    x_ref[:, :3] = theta
    x_ref[:, 3:] = rng.uniform(-0.5, 0.5, (n, 9))
    x_ref[:, 5] += HEIGHT
    x0 = np.concatenate([rng.uniform(-0.2, 0.2, 3), [0.0, 0.0, HEIGHT], rng.uniform(-0.5, 0.5, 6),
                         [mk.GRAVITY_STATE]])
    s_ref = rng.integers(0, 2, (n, 4)).astype(float)
    s_ref[0] = [1.0, 0.0, 0.0, 1.0]
    return x0, x_ref, p_ref, s_ref


class WholeBodyTest(unittest.TestCase):
    """5.4.1: mass, CoM and composite inertia as pinocchio computes them for the same joint angles,
    the wheels of the legs in contact removed from the model; the joint angles by forward kinematics."""

    @classmethod
    def setUpClass(cls):
        cls.wb = WholeBodyKernel(ROBOT)
        base = ROBOT.pin_model
        cls.wheels = [base.getJointId(n) for n in ROBOT.wheel_joint_names]
        cls.q_index = [base.joints[base.getJointId(n)].idx_q for n in ROBOT.leg_joint_names]

    def pinocchio_body(self, q_legs: np.ndarray, contact: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass, CoM, inertia about the CoM) in B with the base at identity, by pinocchio."""
        model = pin.Model(ROBOT.pin_model)
        for leg, jid in enumerate(self.wheels):
            if contact[leg] > 0.5:  # a wheel on the ground rolls and does not move with the body
                model.inertias[jid] = pin.Inertia.Zero()
        data = model.createData()
        q = pin.neutral(model)
        q[self.q_index] = q_legs.ravel()
        M = pin.crba(model, data, q)
        com = pin.centerOfMass(model, data, q)
        pin.ccrba(model, data, q, np.zeros(model.nv))
        return M[0, 0], com, data.Ig.inertia

    def test_against_pinocchio(self):
        rng = np.random.default_rng(11)
        for _ in range(4):
            _, x_ref, p_ref, s_ref = random_plan(rng)
            theta = x_ref[:, mk.THETA:mk.THETA + 3].copy()
            out = self.wb.compute(theta, p_ref, s_ref)
            self.assertTrue(out.reachable.all())
            for k in range(N):
                np.testing.assert_allclose(out.R[k], pin.rpy.rpyToMatrix(theta[k]), atol=1e-15)
                m, com, inertia = self.pinocchio_body(out.q[k], s_ref[k])
                self.assertAlmostEqual(out.mass[k], m, delta=1e-12)
                np.testing.assert_allclose(out.com[k], com, atol=1e-14)
                np.testing.assert_allclose(out.inertia[k], inertia, atol=1e-14)
                # the inverse kinematics put each touch-down point where the plan wants it (Eq. 4.4)
                target = p_ref[k] @ out.R[k] - ROBOT.leg_geometry.hip_offsets
                np.testing.assert_allclose(kin.touchdown_point(ROBOT.leg_geometry, out.q[k]), target, atol=1e-10)

    def test_unreachable_foot_is_flagged_and_clamped(self):
        _, x_ref, p_ref, s_ref = random_plan(np.random.default_rng(2))
        p_ref[3, 1, 2] = -1.0  # a metre below the hip: out of reach
        out = self.wb.compute(x_ref[:, mk.THETA:mk.THETA + 3].copy(), p_ref, s_ref)
        self.assertFalse(out.reachable[3, 1])
        self.assertEqual(out.reachable.sum(), 4 * N - 1)
        self.assertTrue(np.isfinite(out.q).all() and np.isfinite(out.inertia).all())


def random_body(rng: np.random.Generator, n: int = N):
    """Inputs of discrete_dynamics unrelated to any robot: orientation, an SPD inertia, CoM, mass, feet."""
    theta = rng.uniform(-0.6, 0.6, (n, 3))
    R = np.array([pin.rpy.rpyToMatrix(t) for t in theta])
    L = rng.normal(size=(n, 3, 3))
    inertia = L @ L.transpose(0, 2, 1) + 0.1 * np.eye(3)
    return theta, R, inertia, rng.uniform(-0.05, 0.05, (n, 3)), rng.uniform(10.0, 13.0, n), \
        rng.uniform(-0.4, 0.4, (n, 4, 3))


def continuous_model(theta, R, inertia, com, mass, feet, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """A_t, B_t read back from the kernel: Ad(dt) is a polynomial in dt whose linear term is dt A_t
    (dt B_t), so the central difference over +-h gives them exactly up to rounding."""
    Ap, Bp = mk.discrete_dynamics(theta, R, inertia, com, mass, feet, h)
    Am, Bm = mk.discrete_dynamics(theta, R, inertia, com, mass, feet, -h)
    return (Ap - Am) / (2 * h), (Bp - Bm) / (2 * h)


def rigid_body_rate(x: np.ndarray, u: np.ndarray, R_k, inertia_B, com_B, mass, feet) -> np.ndarray:
    """d/dt x of the single rigid body of step k (Eq. 5.41-5.46, omega x I omega dropped as in Eq.
    5.44): theta_dot from omega by the orientation's own derivative, pdot, I_G omega_dot = sum r x f,
    m pddot = sum f + m g, g_z constant. The world inertia and the moment arms are those of the
    step's orientation theta_k (R_k), as Eq. 5.46 has them; the Euler rates are x's own."""
    h, theta = 1e-6, x[mk.THETA:mk.THETA + 3]
    R = pin.rpy.rpyToMatrix(theta)
    # omega = sum_i vee(dR/dtheta_i R^T) theta_dot_i: those are the columns of E, theta_dot = E^-1 omega
    E = np.column_stack([_vee((pin.rpy.rpyToMatrix(theta + h * e) - pin.rpy.rpyToMatrix(theta - h * e))
                              / (2 * h) @ R.T) for e in np.eye(3)])
    f = u.reshape(4, 3)
    r = feet - R_k @ com_B
    inertia_G = R_k @ inertia_B @ R_k.T
    out = np.zeros(mk.NX)
    out[mk.THETA:mk.THETA + 3] = np.linalg.solve(E, x[mk.OMEGA:mk.OMEGA + 3])
    out[mk.POS:mk.POS + 3] = x[mk.VEL:mk.VEL + 3]
    out[mk.OMEGA:mk.OMEGA + 3] = np.linalg.solve(inertia_G, np.cross(r, f).sum(axis=0))
    out[mk.VEL:mk.VEL + 3] = f.sum(axis=0) / mass + [0.0, 0.0, x[mk.G_Z]]
    return out


def _vee(W: np.ndarray) -> np.ndarray:
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


class DynamicsTest(unittest.TestCase):
    def test_continuous_model_is_the_rigid_body_dynamics(self):
        """A_t, B_t (Eq. 5.48) as the Jacobians, by central differences, of the rigid-body rates at
        omega = 0 (there the Euler-rate map's own dependence on theta drops out, as the MPC assumes)."""
        rng = np.random.default_rng(4)
        theta, R, inertia, com, mass, feet = random_body(rng)
        A, B = continuous_model(theta, R, inertia, com, mass, feet)
        h = 1e-4
        for k in range(N):
            args = R[k], inertia[k], com[k], mass[k], feet[k]
            x = np.concatenate([theta[k], rng.normal(size=3), np.zeros(3), rng.normal(size=3), [mk.GRAVITY_STATE]])
            u = rng.normal(size=mk.NU) * 20.0
            Jx = np.column_stack([(rigid_body_rate(x + h * e, u, *args) - rigid_body_rate(x - h * e, u, *args))
                                  / (2 * h) for e in np.eye(mk.NX)])
            Ju = np.column_stack([(rigid_body_rate(x, u + h * e, *args) - rigid_body_rate(x, u - h * e, *args))
                                  / (2 * h) for e in np.eye(mk.NU)])
            np.testing.assert_allclose(A[k], Jx, atol=1e-7)
            np.testing.assert_allclose(B[k], Ju, atol=1e-7)
            # and the model itself at that point: x_dot = A x + B u
            np.testing.assert_allclose(A[k] @ x + B[k] @ u, rigid_body_rate(x, u, *args), atol=1e-7)

    def test_discretisation_is_the_matrix_exponential(self):
        """Eq. 5.50/5.51: [[Ad, Bd], [0, I]] = expm(dt [[A_t, B_t], [0, 0]]) by scipy."""
        theta, R, inertia, com, mass, feet = random_body(np.random.default_rng(1))
        A, B = continuous_model(theta, R, inertia, com, mass, feet)
        Ad, Bd = mk.discrete_dynamics(theta, R, inertia, com, mass, feet, DT)
        for k in range(N):
            M = np.zeros((mk.NX + mk.NU, mk.NX + mk.NU))
            M[:mk.NX, :mk.NX], M[:mk.NX, mk.NX:] = A[k], B[k]
            E = scipy.linalg.expm(DT * M)
            np.testing.assert_allclose(Ad[k], E[:mk.NX, :mk.NX], rtol=0, atol=1e-11)
            np.testing.assert_allclose(Bd[k], E[:mk.NX, mk.NX:], rtol=0, atol=1e-11 * np.abs(Bd[k]).max())


class CondensedQpTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.solver = MpcSolver(ROBOT, MpcConfig())

    def problem(self, seed: int):
        x0, x_ref, p_ref, s_ref = random_plan(np.random.default_rng(seed))
        _, Ad, Bd = self.solver.dynamics(x0, x_ref, p_ref, s_ref, DT)
        prog = self.solver.program(s_ref)
        Su = np.zeros((N, mk.NX, prog.n_u))
        free = mk.condense(Ad, Bd, x0, prog.cols, prog.offsets, Su)
        return x0, x_ref, s_ref, Ad, Bd, prog, Su, free

    @staticmethod
    def roll(Ad, Bd, x0, s_ref, U, kept) -> np.ndarray:
        """x_1..x_N of Eq. 5.52 step by step, the kept force components from U, swing legs' zero."""
        u = np.zeros(N * mk.NU)
        u[kept] = U
        u = u.reshape(N, mk.NU)
        assert np.all(u[np.repeat(s_ref < 0.5, 3, axis=1)] == 0.0)
        X, x = np.zeros((N, mk.NX)), x0
        for k in range(N):
            x = X[k] = Ad[k] @ x + Bd[k] @ u[k]
        return X

    def test_prediction_is_the_dynamics_rolled_forward(self):
        rng = np.random.default_rng(7)
        for seed in range(4):
            x0, _, s_ref, Ad, Bd, prog, Su, free = self.problem(seed)
            np.testing.assert_allclose(free, self.roll(Ad, Bd, x0, s_ref, np.zeros(prog.n_u), prog.kept),
                                       rtol=0, atol=1e-12)
            for _ in range(3):
                U = rng.normal(size=prog.n_u) * 30.0
                want = self.roll(Ad, Bd, x0, s_ref, U, prog.kept)
                np.testing.assert_allclose(mk.predict(Su, free, U), want, rtol=0, atol=1e-11)
            for k in range(N):  # causal: step k's state depends on no later input
                self.assertTrue(np.all(Su[k, :, prog.offsets[k + 1]:] == 0.0))

    def test_cost_is_the_tracking_cost(self):
        """1/2 U^T H U + g^T U = scale (J(U) - J(0)), J the cost of Eq. 3.3 evaluated on the rolled-out
        trajectory: sum_k (x_k - x_ref_k)^T Q (x_k - x_ref_k) + r |U|^2."""
        rng = np.random.default_rng(8)
        q_w, r_w = self.solver.q_weights, 4e-5
        for seed in range(4):
            x0, x_ref, s_ref, Ad, Bd, prog, Su, free = self.problem(seed)
            x_ref13 = np.hstack([x_ref, np.full((N, 1), mk.GRAVITY_STATE)])
            H, g, scale = mk.qp_cost(Su, free, x_ref13, q_w, r_w, prog.offsets)
            self.assertTrue(np.array_equal(H, H.T))
            self.assertAlmostEqual(np.max(np.diag(H)), 1.0, places=14)
            self.assertGreater(np.linalg.eigvalsh(H).min(), 0.0)
            rolled = (x0, s_ref, Ad, Bd, prog.kept, x_ref13, q_w, r_w)
            j0 = self.tracking_cost(np.zeros(prog.n_u), *rolled)
            for _ in range(4):
                U = rng.normal(size=prog.n_u) * 20.0
                quad = 0.5 * U @ H @ U + g @ U
                self.assertAlmostEqual(quad / (scale * (self.tracking_cost(U, *rolled) - j0)), 1.0, places=9)

    def tracking_cost(self, U, x0, s_ref, Ad, Bd, kept, x_ref13, q_w, r_w) -> float:
        e = self.roll(Ad, Bd, x0, s_ref, U, kept) - x_ref13
        return float(np.sum(e * e * q_w) + r_w * U @ U)


if __name__ == "__main__":
    unittest.main()
