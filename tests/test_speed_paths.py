"""The per-tick fast paths of issue 10 against numpy's own functions, pinocchio and a dense assembly
of the QP matrix."""

from __future__ import annotations

import math
import unittest

import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from hybrid_drake.control.stand_hold import nan_to_num_scalar
from hybrid_drake.control.wbic_qp import N_BASE, ReactionForceQp
from hybrid_drake.model.contact_velocity import wheel_aware_matrix, wheel_centre_matrix
from hybrid_drake.model.kinematics import LegConstants
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import quaternion_to_rotation

ROBOT = RobotModel.load("wheeled_mini_cheetah")


class NanToNumScalarTest(unittest.TestCase):
    def test_matches_numpy(self):
        for x in (np.nan, np.inf, -np.inf, 0.0, -0.0, 1.25, -3.5e300, np.float64(2.0), 7):
            got, want = nan_to_num_scalar(x), float(np.nan_to_num(x))
            self.assertEqual(got, want, x)
            self.assertEqual(math.copysign(1.0, got), math.copysign(1.0, want), x)


class QuaternionRotationTest(unittest.TestCase):
    def test_floats_and_numpy_scalars_agree_bitwise_and_match_pinocchio(self):
        rng = np.random.default_rng(4)
        for _ in range(200):
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            R = quaternion_to_rotation(q)
            np.testing.assert_array_equal(R, quaternion_to_rotation(tuple(q)))  # numpy float64 scalars
            expected = pin.Quaternion(q[0], q[1], q[2], q[3]).toRotationMatrix()
            np.testing.assert_allclose(R, expected, atol=1e-14)


class MeasurementListsTest(unittest.TestCase):
    def test_numpy_and_list_inputs_give_the_same_bits(self):
        k = LegConstants(ROBOT.leg_geometry)
        rng = np.random.default_rng(5)
        for _ in range(50):
            R = quaternion_to_rotation(_unit(rng))
            w, q, qd, rate = rng.normal(size=3), rng.normal(size=12), rng.normal(size=12), rng.normal(size=4)
            np.testing.assert_array_equal(wheel_aware_matrix(k, R, w, q, qd, rate),
                                          wheel_aware_matrix(k, R, tuple(w), tuple(q), tuple(qd), tuple(rate)))
            np.testing.assert_array_equal(wheel_centre_matrix(k, R, w, q, qd),
                                          wheel_centre_matrix(k, R, tuple(w), tuple(q), tuple(qd)))


def _unit(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


class ReactionForceQpDataTest(unittest.TestCase):
    def test_constraint_matrix_is_the_dense_one(self):
        """After an update the QP's A is [A_ff, -J_cf^T; 0, W] entry for entry."""
        rng = np.random.default_rng(6)
        for nc in range(1, 5):
            qp = ReactionForceQp(nc, 0.6, 150.0, 1e-5, 400)
            for _ in range(3):
                A_ff = rng.normal(size=(N_BASE, N_BASE))
                A_ff = A_ff @ A_ff.T + N_BASE * np.eye(N_BASE)
                Jcf_T = rng.normal(size=(N_BASE, 3 * nc))
                f = np.tile([0.0, 0.0, 30.0], nc)
                qp.solve(A_ff, Jcf_T, rng.normal(size=N_BASE), f)
                A = sp.csc_matrix((qp._Ax, qp._A.indices, qp._A.indptr), shape=qp._A.shape).toarray()
                dense = np.zeros_like(A)
                dense[:N_BASE] = np.hstack([A_ff, -Jcf_T])
                dense[N_BASE:, N_BASE:] = qp.W
                np.testing.assert_array_equal(A, dense)


if __name__ == "__main__":
    unittest.main()
