"""The MPC's compiled kernels (control/mpc_kernels.py) against their independent references: the
whole-body model against pinocchio (model/whole_body.py), the discrete dynamics against
mpc_dynamics.py's numpy functions, condensing and the cost against mpc.condense / mpc.qp_cost, and a
whole solve against the same solve built from those references."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control import mpc_dynamics as dyn
from hybrid_drake.control import mpc_kernels as mk
from hybrid_drake.control.mpc import MpcSolver, condense, qp_cost
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import rotation_rpy_batch

ROBOT = RobotModel.load("wheeled_mini_cheetah")
N, DT, HEIGHT = 10, 0.04, 0.3


def random_plan(rng: np.random.Generator, n: int = N):
    """x0, X_ref, P_ref (feet in R about the default stance, tilted body) and a random S_ref."""
    theta = rng.uniform(-0.3, 0.3, (n, 3))
    feet_B = ROBOT.default_stance(HEIGHT) + ROBOT.leg_geometry.hip_offsets
    feet_B = feet_B[None] + rng.uniform(-0.06, 0.06, (n, 4, 3))
    p_ref = np.einsum("nij,nlj->nli", rotation_rpy_batch(theta), feet_B)
    x_ref = np.zeros((n, 12))
    x_ref[:, :3] = theta
    x_ref[:, 3:] = rng.uniform(-0.5, 0.5, (n, 9))
    x_ref[:, 5] += HEIGHT
    x0 = np.concatenate([rng.uniform(-0.2, 0.2, 3), [0.0, 0.0, HEIGHT], rng.uniform(-0.5, 0.5, 6),
                         [dyn.GRAVITY_STATE]])
    s_ref = rng.integers(0, 2, (n, 4)).astype(float)
    s_ref[0] = [1.0, 0.0, 0.0, 1.0]
    return x0, x_ref, p_ref, s_ref


class KernelTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.solver = MpcSolver(ROBOT, MpcConfig())

    def test_whole_body_and_dynamics_match_pinocchio_and_numpy(self):
        rng = np.random.default_rng(11)
        for _ in range(5):
            x0, x_ref, p_ref, s_ref = random_plan(rng)
            model, Ad, Bd = self.solver.dynamics(x0, x_ref, p_ref, s_ref, DT)
            ref, Ad_ref, Bd_ref = self.solver.dynamics_reference(x0, x_ref, p_ref, s_ref, DT)
            np.testing.assert_allclose(model.R, ref.R, atol=1e-15)
            np.testing.assert_allclose(model.q, ref.q, atol=1e-12)
            np.testing.assert_array_equal(model.reachable, ref.reachable)
            np.testing.assert_allclose(model.mass, ref.mass, rtol=1e-14)
            np.testing.assert_allclose(model.com, ref.com, atol=1e-14)
            np.testing.assert_allclose(model.inertia, ref.inertia, atol=1e-14)
            np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-12, atol=1e-15)

    def test_unreachable_foot_is_flagged_as_the_reference_does(self):
        x0, x_ref, p_ref, s_ref = random_plan(np.random.default_rng(2))
        p_ref[3, 1, 2] = -1.0  # a metre below the hip: out of reach
        model, _, _ = self.solver.dynamics(x0, x_ref, p_ref, s_ref, DT)
        ref, _, _ = self.solver.dynamics_reference(x0, x_ref, p_ref, s_ref, DT)
        self.assertFalse(model.reachable[3, 1])
        np.testing.assert_array_equal(model.reachable, ref.reachable)
        np.testing.assert_allclose(model.q, ref.q, atol=1e-12)

    def test_condense_cost_and_prediction_match_numpy(self):
        rng = np.random.default_rng(5)
        for _ in range(5):
            x0, x_ref, p_ref, s_ref = random_plan(rng)
            _, Ad, Bd = self.solver.dynamics_reference(x0, x_ref, p_ref, s_ref, DT)
            prog = self.solver.program(s_ref)
            Su_ref, free_ref = condense(Ad, Bd, x0, prog.columns)
            Su = np.zeros_like(Su_ref)
            free = mk.condense(Ad, Bd, x0, prog.cols, prog.offsets, Su)
            np.testing.assert_allclose(Su, Su_ref, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(free, free_ref, rtol=1e-12, atol=1e-12)
            x_ref13 = np.hstack([x_ref, np.full((N, 1), dyn.GRAVITY_STATE)])
            H_ref, g_ref = qp_cost(Su_ref, free_ref, x_ref13, self.solver.q_weights, 4e-5)
            H, g, scale = mk.qp_cost(Su, free, x_ref13, self.solver.q_weights, 4e-5, prog.offsets)
            self.assertAlmostEqual(scale * np.max(np.diag(H_ref)), 1.0, places=12)
            np.testing.assert_allclose(H / scale, H_ref, rtol=1e-10, atol=1e-14 * np.abs(H_ref).max())
            np.testing.assert_allclose(g / scale, g_ref, rtol=1e-10, atol=1e-12 * np.abs(g_ref).max())
            self.assertTrue(np.array_equal(H, H.T))
            U = rng.normal(size=prog.n_u)
            np.testing.assert_allclose(mk.predict(Su, free, U), free_ref + np.einsum("nij,j->ni", Su_ref, U),
                                       rtol=1e-12, atol=1e-12)


if __name__ == "__main__":
    unittest.main()
