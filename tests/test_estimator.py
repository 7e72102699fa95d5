"""State estimator (thesis 4.3.3) on synthetic driving data generated with pinocchio.

The data (estimator_synthetic.py) come from pinocchio's kinematics of the URDF with wheel
rates solved for rolling without slip; they do not use the estimator's formulas.
"""

from __future__ import annotations

import unittest
from dataclasses import replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from synthetic_driving import drive_straight

from hybrid_drake.app.estimator_metrics import estimator_metrics, final_position_error_m, position_rmse_m
from hybrid_drake.config.estimator_config import EstimatorChoice, EstimatorConfig
from hybrid_drake.config.resources import find_scenario
from hybrid_drake.config.scenario import load_scenario
from hybrid_drake.config.typed_yaml import ConfigError, load_typed
from hybrid_drake.diagrams.controller import build_controller
from hybrid_drake.estimation.kalman import KalmanEstimator, SensorSample
from hybrid_drake.estimation.state_estimator import add_estimators
from hybrid_drake.model.estimated_state import (
    CONTACT_POINTS,
    ESTIMATE_SIZE,
    POSITION,
    QUATERNION,
    VELOCITY,
    EstimatedState,
    rpy_from_rotation,
)
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import quaternion_to_rotation

ROBOT = RobotModel.load("wheeled_mini_cheetah")
WHEEL_LIMIT = float(np.min(ROBOT.velocity_limits[3::4]))


def make(variant: str, **kw) -> KalmanEstimator:
    cfg = EstimatorConfig(variant=variant, output_lead_s=0.0, **kw)
    return KalmanEstimator(ROBOT.leg_geometry, cfg, WHEEL_LIMIT, ROBOT.params.hall_pulses_per_rev)


def run_filter(kf: KalmanEstimator, samples: list[SensorSample]):
    state = kf.initial_state()
    est = []
    for s in samples:
        state = kf.step(state, s)
        est.append(kf.estimate(state))
    return np.array(est), state


class DrivingTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.data = drive_straight(ROBOT, speed=2.0, duration=3.0, ramp_s=1.0, height_amplitude=0.03,
                                 height_period_s=1.5, yaw=0.4)

    def test_synthetic_data_rolls_without_slip(self):
        self.assertLess(self.data.max_slip, 1e-9)
        self.assertLess(np.mean([s.wheel_velocity.mean() for s in self.data.samples[-50:]]), -30.0)  # forward: < 0

    def test_wheel_aware_tracks_and_baseline_drifts(self):
        est_w, state_w = run_filter(make("wheel_aware"), self.data.samples)
        est_b, _ = run_filter(make("baseline"), self.data.samples)
        rmse_w = position_rmse_m(est_w[:, POSITION], self.data.position)
        rmse_b = position_rmse_m(est_b[:, POSITION], self.data.position)
        self.assertLess(rmse_w, 0.01)
        self.assertLess(final_position_error_m(est_w[:, POSITION], self.data.position), 0.02)
        self.assertGreater(rmse_b, 3 * rmse_w)
        self.assertGreater(rmse_b, 0.5)  # blind to rolling: the wheel centres look still
        vel_err = np.linalg.norm(est_w[:, VELOCITY] - self.data.velocity, axis=1)
        self.assertLess(np.sqrt(np.mean(vel_err[50:] ** 2)), 0.05)
        self.assertEqual(state_w.rejected, (0, 0, 0))
        # Contact points in G: on the ground, and moving with the robot.
        contacts = est_w[-1, CONTACT_POINTS].reshape(4, 3)
        np.testing.assert_allclose(contacts[:, 2], 0.0, atol=0.01)

    def test_bad_samples_rejected_counted_and_harmless(self):
        samples = list(self.data.samples)
        nan3 = np.full(3, np.nan)
        samples[300] = replace(samples[300], imu_linear_acceleration=nan3)
        samples[400] = replace(samples[400], leg_joint_velocity=np.where(np.arange(12) == 4, np.nan, 0.0))
        samples[500] = replace(samples[500], imu_orientation=samples[499].imu_orientation,
                               imu_angular_velocity=samples[499].imu_angular_velocity,
                               imu_linear_acceleration=samples[499].imu_linear_acceleration)  # repeated
        for k in range(600, len(samples)):  # an encoder jump of 2 rad that stays
            samples[k] = replace(samples[k], wheel_position=samples[k].wheel_position + np.array([0, 2.0, 0, 0]))
        samples[700] = replace(samples[700], wheel_velocity=np.array([0, 1e4, 0, 0]))  # a velocity spike
        samples[800] = replace(samples[800], imu_orientation=np.array([np.inf, 0, 0, 0]))
        for variant in ("wheel_aware", "baseline"):
            kf = make(variant)
            est, state = run_filter(kf, samples)
            self.assertEqual(state.rejected, (3, 1, 2), variant)
            np.testing.assert_array_equal(kf.diagnostics(state), [3, 1, 2, 6])
            self.assertTrue(np.isfinite(est).all())
        clean, _ = run_filter(make("wheel_aware"), self.data.samples)
        est, _ = run_filter(make("wheel_aware"), samples)
        self.assertLess(np.abs(est[:, POSITION] - clean[:, POSITION]).max(), 0.01)

    def test_scheduled_swing_leg_is_ignored(self):
        """A leg whose encoders lie is harmless when the schedule says it swings (xi, Eq. 4.15)."""
        def corrupt(s, schedule):
            q = s.leg_joint_position.copy()
            q[1] += 0.3 * np.sin(40 * q.sum())  # FR hip reads nonsense
            return replace(s, leg_joint_position=q, contact_schedule=schedule)
        swing = np.array([0, 1, 1, 1, 0.5, -1, -1, -1.0])  # FR mid-swing, the others in contact
        stance = np.array([1, 1, 1, 1, -1, -1, -1, -1.0])
        est_swing, _ = run_filter(make("wheel_aware"), [corrupt(s, swing) for s in self.data.samples])
        est_stance, _ = run_filter(make("wheel_aware"), [corrupt(s, stance) for s in self.data.samples])
        rmse_swing = position_rmse_m(est_swing[:, POSITION], self.data.position)
        rmse_stance = position_rmse_m(est_stance[:, POSITION], self.data.position)
        self.assertLess(rmse_swing, 0.015)
        self.assertGreater(rmse_stance, 2 * rmse_swing)


class FullMatrixEquivalenceTest(unittest.TestCase):
    """The per-axis filter is the 24-state KF of Eq. 4.17-4.27 written out with full matrices."""

    def test_matches_full_kalman_filter(self):
        run = drive_straight(ROBOT, speed=1.0, duration=0.4, ramp_s=0.2, height_amplitude=0.02,
                             height_period_s=0.4)
        cfg = EstimatorConfig(output_lead_s=0.0)
        kf = make("wheel_aware")
        dt = 1.0 / 500.0
        I3, Z3 = np.eye(3), np.zeros((3, 3))
        F = np.eye(24)
        F[0:3, 3:6] = dt * I3
        F[6:9, 9:12] = dt * I3
        B = np.zeros((24, 3))
        B[3:6] = dt * I3
        H = np.zeros((36, 24))
        for i in range(4):
            H[3 * i:3 * i + 3] = np.hstack([-I3, Z3, I3, Z3] + [I3 if j == i else Z3 for j in range(4)])
            H[12 + 3 * i:15 + 3 * i, 3:6], H[12 + 3 * i:15 + 3 * i, 9:12] = -I3, I3
            H[24 + 3 * i:27 + 3 * i, 9:12] = I3
        Q = np.diag(np.repeat([cfg.process_noise_position, cfg.process_noise_velocity, cfg.process_noise_drive_position,
                               cfg.process_noise_drive_velocity] + [cfg.process_noise_contact] * 4, 3)) * dt
        R = np.diag(np.repeat([cfg.sensor_noise_contact_position, cfg.sensor_noise_kinematic_velocity,
                               cfg.sensor_noise_drive_velocity], 12))
        state = kf.initial_state()
        x = P = None
        for s in run.samples:
            state = kf.step(state, s)
            quat = s.imu_orientation
            Rwb = quaternion_to_rotation(quat)
            Z = kf.model.measure(Rwb, s.imu_angular_velocity, s.leg_joint_position, s.leg_joint_velocity,
                                 s.wheel_velocity)
            z = np.concatenate([Z[0:4].ravel(), Z[4:8].ravel(), Z[8:12].ravel()])  # (legs x xyz) per block
            if x is None:
                x = state.x.ravel().copy()
                P = np.kron(np.diag(kf.model.p0), I3)
                continue
            u = Rwb @ s.imu_linear_acceleration + np.array([0, 0, -cfg.gravity])
            x = F @ x + B @ u
            P = F @ P @ F.T + Q
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ (z - H @ x)
            P = (np.eye(24) - K @ H) @ P
            np.testing.assert_allclose(state.x.ravel(), x, atol=1e-8)
        for a in range(3):
            np.testing.assert_allclose(state.P[a], P[a::3, a::3], atol=1e-8)
        np.testing.assert_allclose(P[0::3, 1::3], 0.0, atol=1e-12)  # no cross-axis covariance


class ConfigTest(unittest.TestCase):
    def test_defaults_and_strict_loading(self):
        cfg = load_typed(EstimatorConfig, {"contact": {"sigma_c0": 0.1}})
        self.assertEqual(cfg.kappa, 120.0)
        self.assertEqual(cfg.contact.sigma_c0, 0.1)
        with self.assertRaises(ConfigError) as err:
            load_typed(EstimatorConfig, {"kapa": 1.0})
        self.assertIn("kapa", str(err.exception))
        with self.assertRaises(ConfigError):  # the variant is `estimator.variant`'s, one place
            load_typed(EstimatorConfig, {"variant": "baseline"})
        self.assertEqual(load_typed(EstimatorChoice, {"variant": "baseline"}).apply(cfg).variant, "baseline")
        with self.assertRaises(ConfigError):
            load_typed(EstimatorChoice, {"variant": "magic"})
        with self.assertRaises(ConfigError):
            load_typed(EstimatorConfig, {"process_noise_velocity": -1.0})


class LeafSystemTest(unittest.TestCase):
    def build(self, shadow: bool = True):
        builder = DiagramBuilder()
        run = drive_straight(ROBOT, speed=0.0, duration=0.01)
        s = run.samples[0]
        values = {"imu_orientation": s.imu_orientation, "imu_angular_velocity": s.imu_angular_velocity,
                  "imu_linear_acceleration": s.imu_linear_acceleration, "leg_joint_position": s.leg_joint_position,
                  "leg_joint_velocity": s.leg_joint_velocity, "wheel_position": s.wheel_position,
                  "wheel_velocity": s.wheel_velocity}
        sensors = {k: builder.AddSystem(ConstantVectorSource(v)).get_output_port() for k, v in values.items()}
        est = add_estimators(builder, ROBOT, EstimatorConfig(), sensors, shadow=shadow)
        return builder.Build(), est

    def test_shadow_on_demand(self):
        diagram, est = self.build(shadow=False)
        self.assertIsNone(est.shadow)
        self.assertEqual([s.get_name() for s in diagram.GetSystems() if "estimator" in s.get_name()],
                         ["state_estimator"])
        robot, cfg = ROBOT, load_scenario(find_scenario("gait_trot"), ["estimator.shadow=false"]).controller
        controller = build_controller(robot, cfg, shadow=False)
        self.assertFalse(controller.diagram.HasOutputPort("estimated_state_shadow"))
        self.assertTrue(controller.diagram.HasOutputPort("estimated_state"))

    def test_ports_state_in_context_and_reproducible(self):
        diagram, est = self.build()
        self.assertEqual(est.selected.variant, "wheel_aware")
        self.assertEqual(est.shadow.variant, "baseline")
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        sub = est.selected.GetMyContextFromRoot(ctx)
        before = EstimatedState(est.selected.GetOutputPort("estimated_state").Eval(sub))
        self.assertEqual((before.x, before.qw), (0.0, 1.0))  # nothing estimated yet
        sim.AdvanceTo(0.1)
        out = EstimatedState(est.selected.GetOutputPort("estimated_state").Eval(sub))
        self.assertAlmostEqual(out.z, 0.30, delta=0.01)
        self.assertAlmostEqual(out.cp_FR_z, 0.0, delta=0.01)
        self.assertAlmostEqual(out.roll, 0.0, delta=1e-6)
        diag = est.selected.GetOutputPort("estimator_diagnostics").Eval(sub)
        self.assertEqual(diag[1], 49)  # ticks at 0, 2, ..., 98 ms of constant IMU sources: all but the first repeat
        first = est.selected.GetOutputPort("estimated_state").Eval(sub).copy()
        # A second simulator on a fresh context gives the same result: no state on the system.
        sim2 = Simulator(diagram)
        sim2.AdvanceTo(0.1)
        second = est.selected.GetOutputPort("estimated_state").Eval(est.selected.GetMyContextFromRoot(
            sim2.get_context()))
        np.testing.assert_array_equal(first, second)
        p50, p99 = est.selected.timing_ms(sub)
        self.assertGreater(p50, 0.0)


class MetricsTest(unittest.TestCase):
    def test_errors_against_known_offsets(self):
        n = 100
        true_p = np.column_stack([np.linspace(5, 6, n), np.full(n, 2.0), np.full(n, 0.3)])
        true_v = np.tile([1.0, 0, 0], (n, 1))
        est = np.zeros((n, ESTIMATE_SIZE))
        est[:, POSITION] = true_p - [5.0, 2.0, 0.0] + [0.03, 0.04, 0.0]  # G starts under the robot
        est[:, VELOCITY] = true_v + [0.0, 0.1, 0.0]
        est[:, QUATERNION.start] = 1.0
        m = estimator_metrics("wheel_aware", est, true_p, true_v, np.array([[1, 2, 3, 6]]))
        self.assertAlmostEqual(m["position_rmse_m"], 0.05)
        self.assertAlmostEqual(m["final_position_error_m"], 0.05)
        self.assertAlmostEqual(m["velocity_rmse_mps"], 0.1)
        self.assertEqual(m["rejected_samples"], 6)


if __name__ == "__main__":
    unittest.main()


class EstimatedStateContractTest(unittest.TestCase):
    def test_euler_angles_against_drake(self):
        """Eq. 4.1 (R = Rz Ry Rx) against Drake's RollPitchYaw, which uses the same sequence."""
        from pydrake.math import RollPitchYaw

        rng = np.random.default_rng(3)
        for _ in range(50):
            rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
            R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
            np.testing.assert_allclose(rpy_from_rotation(R), rpy, atol=1e-9)

    def test_fields_cover_the_contract(self):
        names = list(EstimatedState.get_fields())
        self.assertEqual(len(names), ESTIMATE_SIZE)
        for field in ("x", "vz", "qw", "roll", "pitch", "yaw", "wz_G", "wx_B", "cp_HL_z"):
            self.assertIn(field, names)
