"""The estimator's kernels (estimation/kalman_kernels.py) against independent sources: numpy's solver,
the textbook covariance update with numpy's inverse (the kernels solve by Cholesky and symmetrise),
the covariance's invariants, the normal CDF for the noise gains, Drake's Euler angles, and the
filter's stated behaviour on a poisoned state."""

from __future__ import annotations

import math
import unittest

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from scipy.stats import norm
from synthetic_driving import drive_straight

from hybrid_drake.config.estimator_config import ContactProbabilityParams, EstimatorConfig
from hybrid_drake.estimation import kalman_kernels as kk
from hybrid_drake.estimation.contact_probability import noise_gains, pack_params
from hybrid_drake.estimation.kalman import FilterState, KalmanEstimator
from hybrid_drake.model.estimated_state import CONTACT_POINTS, POSITION, QUATERNION, RPY, VELOCITY
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")
WHEEL_LIMIT = float(np.min(ROBOT.velocity_limits[3::4]))


def make(variant: str = "wheel_aware", **kw) -> KalmanEstimator:
    return KalmanEstimator(ROBOT.leg_geometry, EstimatorConfig(variant=variant, **kw), WHEEL_LIMIT,
                           ROBOT.params.hall_pulses_per_rev)


class SolveTest(unittest.TestCase):
    def test_cholesky_solve_matches_numpy(self):
        rng = np.random.default_rng(1)
        for m, k in ((12, 8), (12, 6), (3, 1)):
            A = rng.normal(size=(m, m))
            S = A @ A.T + 0.1 * np.eye(m)
            B = rng.normal(size=(m, k))
            np.testing.assert_allclose(kk._solve_spd(S, B), np.linalg.solve(S, B), rtol=1e-9, atol=1e-10)

    def test_covariance_steps_match_the_dense_equations(self):
        """Eq. 4.18 and 4.24-4.27 for one axis, written with numpy's dense matrices."""
        kf = make()
        rng = np.random.default_rng(2)
        A = rng.normal(size=(8, 8))
        P0 = A @ A.T + np.eye(8)
        q = rng.uniform(0.01, 1.0, 8)
        P = np.empty((8, 8))
        kk._predict_covariance(kf.F, P0, q, P)
        np.testing.assert_allclose(P, kf.F @ P0 @ kf.F.T + np.diag(q), rtol=1e-12)
        H, r = kf.H[0], rng.uniform(0.01, 1.0, 12)
        KT = np.empty((12, 8))
        Pc = P.copy()
        kk._correct_covariance(H, r, Pc, KT)
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + np.diag(r))
        np.testing.assert_allclose(KT, K.T, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Pc, (np.eye(8) - K @ H) @ P, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(Pc, Pc.T)

    def test_covariance_stays_symmetric_positive_definite_and_a_measurement_shrinks_it(self):
        """Over a drive, per axis and model: F P F^T + Q and the corrected P are symmetric (the latter
        bit for bit) positive definite, and the correction takes information only: P_predicted - P_corrected >= 0."""
        samples = drive_straight(ROBOT, speed=1.0, duration=0.3, ramp_s=0.1, yaw=0.2).samples
        schedule = np.array([1, 0, 1, 1, 0.3, 0.5, -1, 0.9])
        for variant in ("wheel_aware", "baseline"):
            kf = make(variant)
            xi = noise_gains(schedule, kf.cfg[kk.C_CONTACT:], kf.config.kappa)
            q = kf.q_dt.copy()
            q[kf.model.contact_rows] *= xi
            r = kf.model.r_base * xi[kf.model.r_leg]
            state = kf.initial_state()
            for k, s in enumerate(samples):
                state = kf.step(state, s)
                if k % 15:
                    continue
                for a in range(3):
                    pred, post, KT = np.empty((kf.model.n, kf.model.n)), None, np.empty((kf.model.m, kf.model.n))
                    kk._predict_covariance(kf.F, state.P[a], q, pred)
                    post = pred.copy()
                    kk._correct_covariance(kf.H[a], r, post, KT)
                    np.testing.assert_allclose(pred, pred.T, rtol=1e-14, atol=0.0)  # F P F^T + Q, as summed
                    for M in (post, state.P[a]):  # symmetrised by the correction
                        np.testing.assert_array_equal(M, M.T)
                    for M in (pred, post, state.P[a]):
                        self.assertGreater(np.linalg.eigvalsh(M).min(), 0.0)
                    shrink = np.linalg.eigvalsh(pred - post)
                    self.assertGreater(shrink.min(), -1e-12 * np.abs(shrink).max(), (variant, k, a))
                    self.assertGreater(shrink.max(), 0.0)  # and it does take some


class NoiseGainTest(unittest.TestCase):
    def test_one_plus_kappa_times_the_contact_doubt(self):
        """xi = 1 + kappa (1 - P(c)) (Eq. 4.15) where P(c) of Eq. 4.9 is a normal CDF: one sigma past
        the touch-down of a stance, one sigma past the lift-off of a swing, mid-stance, at a switch."""
        p = ContactProbabilityParams(mu_c0=0.1, sigma_c0=0.04, sigma_s0=0.08)
        schedule = np.array([1, 0, 1, 0, p.mu_c0 + p.sigma_c0, p.mu_s0 + p.sigma_s0, 0.5, p.mu_s1])
        xi = noise_gains(schedule, pack_params(p), 120.0)
        want_p = [norm.cdf(1.0), norm.cdf(-1.0), 1.0, 0.5]
        np.testing.assert_allclose(xi, 1.0 + 120.0 * (1.0 - np.array(want_p)), rtol=0.0, atol=1e-11)

    def test_no_phase_and_non_finite_entries(self):
        schedule = np.array([0.3, 2.0, np.nan, 1.0, -1.0, -1.0, 0.5, np.inf])
        xi = noise_gains(schedule, pack_params(ContactProbabilityParams()), 10.0)
        np.testing.assert_allclose(xi, [1.0 + 10.0 * 0.7, 1.0, 1.0, 1.0])


class OutputsTest(unittest.TestCase):
    def test_estimate_layout_against_drake_and_the_state(self):
        kf = make(output_lead_s=0.01)
        state = kf.initial_state()
        for s in drive_straight(ROBOT, speed=1.0, duration=0.2, ramp_s=0.1, yaw=0.3).samples:
            state = kf.step(state, s)
        est = kf.estimate(state)
        self.assertGreater(abs(est[RPY][2]), 0.1)  # the robot has turned: the angles mean something
        np.testing.assert_allclose(est[RPY], RollPitchYaw(RotationMatrix(Quaternion(est[QUATERNION]))).vector(),
                                   atol=1e-12)
        np.testing.assert_allclose(est[POSITION], state.x[0] + 0.01 * state.x[1], atol=1e-15)
        np.testing.assert_allclose(est[VELOCITY], state.x[1], atol=0.0)
        m = kf.model  # wheel-aware: the contact points are leg-fixed, plus the driving displacement p_w
        np.testing.assert_allclose(est[CONTACT_POINTS], (state.x[m.contact_rows] + state.x[m.PW]).ravel(), atol=1e-15)


class PoisonedStateTest(unittest.TestCase):
    def test_a_non_finite_result_keeps_the_state_and_counts(self):
        """A prediction that overflows is not taken: x and P stay, `non_finite` counts one, no gain."""
        samples = drive_straight(ROBOT, speed=0.5, duration=0.2, ramp_s=0.1).samples
        for variant in ("wheel_aware", "baseline"):
            kf = make(variant)
            state = kf.initial_state()
            for s in samples[:-1]:
                state = kf.step(state, s)
            vec = state.vec.copy()
            x = vec[:3 * kf.model.n].reshape(kf.model.n, 3)
            x[kf.model.P, 0] = x[kf.model.PDOT, 0] = 1.797e308  # the next p = p + dt v overflows
            state = FilterState(vec, kf.model.n, kf.model.m)
            after = kf.step(state, samples[-1])
            self.assertEqual(after.rejected, (1, 0, 0), variant)
            np.testing.assert_array_equal(after.x, state.x)
            np.testing.assert_array_equal(after.P, state.P)
            self.assertIsNone(after.gain)
            self.assertIsNone(after.gain_xi)
            self.assertTrue(after.initialized)
            self.assertTrue(np.isfinite(kf.estimate(after)[QUATERNION]).all())
            self.assertFalse(after.vec.flags.writeable)  # a value: never written after the step
            self.assertTrue(math.isfinite(kf.diagnostics(after)[3]))


if __name__ == "__main__":
    unittest.main()


class LeafSystemStateTest(unittest.TestCase):
    def test_context_state_is_the_python_filter_step_for_step(self):
        """The LeafSystem feeds the kernel its ports in order and keeps the state in place: its Context
        holds the bits `KalmanEstimator.step` (the same kernel, called from Python) gives on the
        same samples. A port read in the wrong order or a state written back wrongly would differ."""
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import ConstantVectorSource

        from hybrid_drake.estimation.state_estimator import add_estimators
        from hybrid_drake.model.robot_interface import ROBOT_OUTPUTS

        s = drive_straight(ROBOT, speed=0.5, duration=0.05, ramp_s=0.02).samples[-1]
        builder = DiagramBuilder()
        sensors = {k: builder.AddSystem(ConstantVectorSource(getattr(s, k))).get_output_port() for k in ROBOT_OUTPUTS}
        schedule = builder.AddSystem(ConstantVectorSource(np.array([1, 0, 0, 1, 0.3, 0.6, 0.6, 0.3]))).get_output_port()
        est = add_estimators(builder, ROBOT, EstimatorConfig(), sensors, schedule, shadow=False).selected
        simulator = Simulator(builder.Build())
        simulator.AdvanceTo(0.02)  # ticks at 0, 2, ..., 18 ms
        context = est.GetMyContextFromRoot(simulator.get_context())
        kf = make()
        state = kf.initial_state()
        sample = type(s)(**{**vars(s), "contact_schedule": np.array([1, 0, 0, 1, 0.3, 0.6, 0.6, 0.3])})
        for _ in range(10):
            state = kf.step(state, sample)
        self.assertEqual(est.filter_state(context).rejected, state.rejected)
        np.testing.assert_array_equal(est.filter_state(context).vec, state.vec)
        np.testing.assert_array_equal(est.GetOutputPort("estimated_state").Eval(context), kf.estimate(state))
        self.assertEqual(state.rejected, (0, 9, 0))  # constant sources: every IMU sample after the first repeats
