"""Comprehensive contact-point velocity (Eq. 4.10, 4.11) against pinocchio's rigid-body velocities.

Reference: with the free-flyer's linear velocity zero, pinocchio gives the velocity of the
tire's material point at its true contact with flat ground (lowest point of the torus along
world -z). Rolling without slipping means that point is at rest, so the body velocity is minus
that velocity. The module's body velocity v_drive - v_kin (Eq. 4.11) must equal it.
"""

from __future__ import annotations

import unittest

import numpy as np
import pinocchio as pin

from hybrid_drake.model import contact_velocity as cv
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")
GEOM = ROBOT.leg_geometry
M = ROBOT.pin_model


def _idx_q(name: str) -> int:
    return M.joints[M.getJointId(name)].idx_q


def _idx_v(name: str) -> int:
    return M.joints[M.getJointId(name)].idx_v


def no_slip_body_velocity(R_WB, w_B, q, qd, wheel_rate) -> np.ndarray:
    """(4, 3) body velocity in G that keeps each wheel's true contact point at rest, via pinocchio."""
    d = M.createData()
    qq = pin.neutral(M)
    qq[3:7] = pin.Quaternion(R_WB).coeffs()  # x, y, z, w
    v = np.zeros(M.nv)
    v[3:6] = w_B  # free-flyer velocity is in the body frame: (linear, angular)
    for i, name in enumerate(ROBOT.leg_joint_names):
        qq[_idx_q(name)] = q.reshape(-1)[i]
        v[_idx_v(name)] = qd.reshape(-1)[i]
    for i, name in enumerate(ROBOT.wheel_joint_names):
        v[_idx_v(name)] = wheel_rate[i]
    pin.forwardKinematics(M, d, qq, v)
    out = np.zeros((4, 3))
    down = np.array([0.0, 0.0, -1.0])
    for i, name in enumerate(ROBOT.wheel_joint_names):
        jid = M.getJointId(name)
        X = d.oMi[jid]
        axis = X.rotation[:, 1]
        u = down - axis * (axis @ down)
        p = X.translation + GEOM.r * u / np.linalg.norm(u) + GEOM.b_end * down
        vel = d.v[jid]  # spatial velocity of the wheel in its own frame
        p_local = X.rotation.T @ (p - X.translation)
        out[i] = -X.rotation @ (vel.linear + np.cross(vel.angular, p_local))
    return out


def random_case(rng: np.random.Generator, tilt: float):
    rpy = np.array([rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt), rng.uniform(-np.pi, np.pi)])
    R = pin.rpy.rpyToMatrix(*rpy)
    q = np.column_stack([rng.uniform(-0.5, 0.5, 4), rng.uniform(-1.2, 1.0, 4), rng.uniform(0.6, 2.4, 4)])
    qd = rng.normal(0, 2.0, (4, 3))
    w_B = rng.normal(0, 1.0, 3)
    wheel = rng.normal(0, 30.0, 4)
    return R, w_B, q, qd, wheel


class ContactVelocityTest(unittest.TestCase):
    def test_body_velocity_matches_pinocchio_no_slip_any_tilt(self):
        rng = np.random.default_rng(0)
        for _ in range(100):
            R, w_B, q, qd, wheel = random_case(rng, tilt=0.5)
            _, v_kin, v_drive = cv.wheel_aware_measurements(GEOM, R, w_B, q, qd, wheel)
            ref = no_slip_body_velocity(R, w_B, q, qd, wheel)
            np.testing.assert_allclose(v_drive - v_kin, ref, atol=1e-9)

    def test_level_body_closed_form_of_eq_4_10(self):
        rng = np.random.default_rng(1)
        for _ in range(20):
            _, w_B, q, qd, wheel = random_case(rng, tilt=0.0)
            yaw = rng.uniform(-np.pi, np.pi)
            R = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
            _, _, v_drive = cv.wheel_aware_measurements(GEOM, R, w_B, q, qd, wheel)
            v_B = v_drive @ R  # back into the body frame
            sigma = qd[:, 1] + qd[:, 2] + wheel
            np.testing.assert_allclose(v_B[:, 0], -sigma * cv.rolling_radius(GEOM, q[:, 0], 0.0), atol=1e-12)
            np.testing.assert_allclose(v_B[:, 1], -qd[:, 0] * GEOM.b_end, atol=1e-12)
            np.testing.assert_allclose(v_B[:, 2], 0.0, atol=1e-12)

    def test_negative_wheel_velocity_drives_forward(self):
        q = np.tile([0.0, -0.6, 1.2], (4, 1))
        _, v_kin, v_drive = cv.wheel_aware_measurements(GEOM, np.eye(3), np.zeros(3), q, np.zeros((4, 3)),
                                                        np.full(4, -20.0))
        np.testing.assert_allclose(v_drive - v_kin, np.tile([20.0 * GEOM.a_end, 0, 0], (4, 1)), atol=1e-12)

    def test_driving_point_moves_with_the_body_frame_point(self):
        """v_drive is the velocity in G of the leg-fixed point p_cp (finite differences through pinocchio)."""
        rng = np.random.default_rng(2)
        R, w_B, q, qd, wheel = random_case(rng, tilt=0.3)
        p_rel, v_kin, v_drive = cv.wheel_aware_measurements(GEOM, R, w_B, q, qd, wheel)
        v_body = v_drive - v_kin
        dt = 1e-6
        R2 = R @ pin.exp3(w_B * dt)
        p_rel2, _, _ = cv.wheel_aware_measurements(GEOM, R2, w_B, q + qd * dt, qd, wheel)
        np.testing.assert_allclose((p_rel2 - p_rel) / dt + v_body, v_drive, atol=1e-5)

    def test_baseline_is_the_wheel_centre(self):
        rng = np.random.default_rng(3)
        R, w_B, q, qd, _ = random_case(rng, tilt=0.3)
        p_c, v_c = cv.wheel_centre_measurements(GEOM, R, w_B, q, qd)
        p_cp, _, _ = cv.wheel_aware_measurements(GEOM, R, w_B, q, qd, np.zeros(4))
        r, b, c1 = GEOM.r, GEOM.b_end, np.cos(q[:, 0])  # |r (0, s1, -c1) - b z| of Eq. 4.4
        np.testing.assert_allclose(np.linalg.norm(p_cp - p_c, axis=1), np.sqrt(r**2 + b**2 + 2 * r * b * c1))
        # Rigid body with locked joints: centre velocity relative to the body is w x c.
        _, v0 = cv.wheel_centre_measurements(GEOM, R, w_B, q, np.zeros((4, 3)))
        np.testing.assert_allclose(v0, np.cross(R @ w_B, p_c), atol=1e-12)
        self.assertFalse(np.allclose(v_c, v0))


if __name__ == "__main__":
    unittest.main()
