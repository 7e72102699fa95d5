"""Leg kinematics (thesis 4.2) against pinocchio's kinematics of the URDF.

The reference touch-down point is computed from pinocchio's placement of each wheel joint:
the lowest point over flat ground of the tire torus (tire-circle radius r = a_end - b_end
in the wheel plane, tube radius b_end), i.e. wheel centre + r * (the unit vector in the
wheel plane pointing most downwards) - b_end * z. Nothing here reuses Eq. 4.4.
"""

from __future__ import annotations

import unittest

import numpy as np
import pinocchio as pin

from hybrid_drake.model import kinematics as kin
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")
GEOM = ROBOT.leg_geometry


def random_leg_angles(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4, 3) joint angles uniformly within the URDF limits."""
    lo, hi = ROBOT.leg_position_limits
    return rng.uniform(lo, hi, size=(n, 4, 3))


def pin_wheel_frames(q_legs: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """Wheel centres and spin axes (4, 3) in the body frame from pinocchio, base at identity."""
    m = ROBOT.pin_model
    d = m.createData()
    q = pin.neutral(m)
    for i, name in enumerate(ROBOT.leg_joint_names):
        q[m.joints[m.getJointId(name)].idx_q] = q_legs.reshape(-1)[i]
    pin.forwardKinematics(m, d, q)
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    centres, axes = np.zeros((4, 3)), np.zeros((4, 3))
    for i, name in enumerate(ROBOT.wheel_joint_names):
        jid = m.getJointId(name)
        centres[i] = d.oMi[jid].translation
        axes[i] = d.oMi[jid].rotation[:, 1]  # the joint axis is the frame's y (URDF axis 0 -1 0)
    return centres, axes, {"model": m, "data": d, "q": q}


def torus_lowest_point(centre: np.ndarray, axis: np.ndarray, r: float, b: float) -> np.ndarray:
    """Lowest point of a torus over flat ground (down = -z), independent of Eq. 4.4."""
    down = np.array([0.0, 0.0, -1.0])
    axis = axis / np.linalg.norm(axis)
    in_plane = down - axis * (down @ axis)
    return centre + r * in_plane / np.linalg.norm(in_plane) + b * down


class TouchdownPointTest(unittest.TestCase):
    def test_matches_pinocchio_torus_for_random_angles_all_legs(self):
        rng = np.random.default_rng(0)
        for q in random_leg_angles(rng, 200):
            centres, axes, _ = pin_wheel_frames(q)
            p = GEOM.hip_offsets + kin.touchdown_point(GEOM, q)
            c = GEOM.hip_offsets + kin.wheel_center(GEOM, q)
            for leg in range(4):
                ref = torus_lowest_point(centres[leg], axes[leg], GEOM.r, GEOM.b_end)
                np.testing.assert_allclose(p[leg], ref, atol=1e-9, err_msg=f"leg {ROBOT.legs[leg]} q={q[leg]}")
                np.testing.assert_allclose(c[leg], centres[leg], atol=1e-9)

    def test_straight_leg_touches_down_wheel_radius_below_centre(self):
        q = np.zeros((4, 3))
        p = kin.touchdown_point(GEOM, q)
        np.testing.assert_allclose(p[:, 2], -(GEOM.l2 + GEOM.l3 + GEOM.a_end))
        np.testing.assert_allclose(p[:, 1], GEOM.l1)
        np.testing.assert_allclose(p[:, 0], 0.0)

    def test_default_stance_height_is_reached(self):
        q, ok = kin.inverse_kinematics(GEOM, ROBOT.default_stance())
        self.assertTrue(ok.all())
        np.testing.assert_allclose(kin.touchdown_point(GEOM, q), ROBOT.default_stance(), atol=1e-9)


class JacobianTest(unittest.TestCase):
    def test_matches_finite_differences(self):
        rng = np.random.default_rng(1)
        eps = 1e-6
        for q in random_leg_angles(rng, 100):
            for r in (None, 0.0):
                J = kin.jacobian(GEOM, q, r=r)
                geom = GEOM if r is None else kin.LegGeometry(GEOM.hip_offsets, GEOM.l1, GEOM.l2, GEOM.l3,
                                                              GEOM.b_end, GEOM.b_end)
                for j in range(3):
                    dq = np.zeros((4, 3))
                    dq[:, j] = eps
                    fd = (kin.touchdown_point(geom, q + dq) - kin.touchdown_point(geom, q - dq)) / (2 * eps)
                    np.testing.assert_allclose(J[:, :, j], fd, atol=1e-7, err_msg=f"column {j}, r={r}")

    def test_wheel_centre_jacobian_matches_pinocchio(self):
        rng = np.random.default_rng(2)
        for q in random_leg_angles(rng, 20):
            _, _, pd = pin_wheel_frames(q)
            m, d = pd["model"], pd["data"]
            J = kin.jacobian(GEOM, q, r=0.0)
            for leg, wheel in enumerate(ROBOT.wheel_joint_names):
                J6 = pin.getJointJacobian(m, d, m.getJointId(wheel), pin.LOCAL_WORLD_ALIGNED)
                cols = [m.joints[m.getJointId(n)].idx_v for n in ROBOT.leg_joint_names[3 * leg:3 * leg + 3]]
                np.testing.assert_allclose(J[leg], J6[:3, cols], atol=1e-9)


class InverseKinematicsTest(unittest.TestCase):
    def test_inverts_forward_kinematics(self):
        rng = np.random.default_rng(3)
        qs = random_leg_angles(rng, 2000).reshape(-1, 3)
        h = GEOM.l3[0] * np.cos(qs[:, 1] + qs[:, 2]) + GEOM.l2[0] * np.cos(qs[:, 1])
        qs = qs[h > 0.05][:400]  # the IK's workspace: wheel below the hip in the leg plane
        self.assertGreater(len(qs), 100)
        for start in range(0, len(qs) - 3, 4):
            q = qs[start:start + 4]
            q_ik, ok = kin.inverse_kinematics(GEOM, kin.touchdown_point(GEOM, q))
            self.assertTrue(ok.all(), msg=str(q))
            np.testing.assert_allclose(q_ik, q, atol=1e-8)

    def test_unreachable_targets_flagged_and_finite(self):
        reach = GEOM.l2[0] + GEOM.l3[0]
        targets = np.array([
            [0.0, GEOM.l1[0], -(reach + GEOM.a_end + 0.2)],  # too far below
            [0.0, 0.0, 0.0],  # at the hip
            [5.0, -5.0, 5.0],  # far away
            [0.0, GEOM.l1[3], -(GEOM.l2[3] - GEOM.l3[3]) * 0.2],  # too close to the hip in the leg plane
        ])
        q, ok = kin.inverse_kinematics(GEOM, targets)
        self.assertFalse(ok.any(), msg=str(ok))
        self.assertTrue(np.isfinite(q).all())

    def test_reachable_flag_true_inside_workspace(self):
        q, ok = kin.inverse_kinematics(GEOM, ROBOT.default_stance(0.25))
        self.assertTrue(ok.all())
        self.assertTrue((q[:, 2] > 0).all(), "knee bends backwards")


if __name__ == "__main__":
    unittest.main()


class ScalarFormTest(unittest.TestCase):
    def test_scalar_wheel_centre_equals_the_vector_form(self):
        """The estimator's per-leg float path (wheel_centre_scalar) is Eq. 4.4/4.6 with r = 0, as
        wheel_center and jacobian(r=0) compute it."""
        rng = np.random.default_rng(7)
        k = kin.LegConstants(GEOM)
        for _ in range(20):
            q = rng.uniform([-0.5, -1.5, 0.5], [0.5, 1.0, 2.5], (4, 3))
            qd = rng.normal(size=(4, 3))
            centre = kin.wheel_center(GEOM, q) + GEOM.hip_offsets
            vel = np.einsum("lij,lj->li", kin.jacobian(GEOM, q, r=0.0), qd)
            for i in range(4):
                c, v, s1, c1 = kin.wheel_centre_scalar(k, i, q.ravel(), qd.ravel())
                np.testing.assert_allclose(c, centre[i], atol=1e-12)
                np.testing.assert_allclose(v, vel[i], atol=1e-12)
                self.assertAlmostEqual(s1, np.sin(q[i, 0]))
