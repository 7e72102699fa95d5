"""The WBIC's robot quantities from pinocchio (thesis 3.2.1, 4.1, 4.2): configuration from the
`estimated_state` contract and the encoders, mass matrix, bias forces, contact and foot
Jacobians with their drift terms, and the body-task Jacobians. Numpy in, numpy out.

Generalised coordinates are pinocchio's (free flyer + 16 joints, nv = 22): base velocity is
(v, omega) in B, joints in pinocchio's order (FL, FR, HL, HR); `WholeBodyModel` maps our leg
order FR, FL, HR, HL onto it. A continuous wheel joint has nq = 2 (cos, sin), nv = 1. The tire is
axisymmetric, so the wheel angle changes nothing here and the model sets it to 0.

Two points per wheel, both at the touch-down point p_cp of Eq. 4.4 (mapped to G):
* the contact point: the tire's material point at p_cp, v = v_c + omega_wheel x (p_cp - c). Its
  Jacobian has a wheel column (rolling, r_eff along the heading), so the contact constraint of
  Eq. 3.16 lets the body drive on its wheels;
* the foot point of the swing task: p_cp as a point of the leg (no wheel column), Eq. 4.6 in G.
Both are exact for the leg geometry of Eq. 4.4: c + r R_abad (0, 0, -1) - b_end z_B.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from hybrid_drake.model.estimated_state import ANGULAR_VELOCITY_B, POSITION, QUATERNION, VELOCITY
from hybrid_drake.model.robot_model import RobotModel

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x, so that skew(a) @ b = a x b."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross(a, b) -> np.ndarray:
    """a x b of 3-vectors with float arithmetic (np.cross costs ~15 us of axis handling per call)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def batch_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (n, 3) arrays."""
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def batch_skew(a: np.ndarray) -> np.ndarray:
    """(n, 3, 3) of [a_k]x."""
    S = np.zeros((a.shape[0], 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    return S


def rotation_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """G_R_B = Rz(yaw) Ry(pitch) Rx(roll) (Eq. 4.1)."""
    return pin.rpy.rpyToMatrix(float(rpy[0]), float(rpy[1]), float(rpy[2]))


def euler_to_angular(rpy: np.ndarray, rpy_dot: np.ndarray, rpy_ddot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angular velocity and acceleration in G from Euler angles of Eq. 4.1 and their rates:
    omega = E(theta) theta_dot, omega_dot = E theta_ddot + E_dot theta_dot. The state command of
    Eq. 5.8 carries Euler rates; the orientation task of Eq. 3.18 works on omega."""
    _, th, ps = (float(a) for a in rpy)
    pd, td, yd = (float(a) for a in rpy_dot)
    pdd, tdd, ydd = (float(a) for a in rpy_ddot)
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ps), math.cos(ps)
    w = np.array([cp * ct * pd - sp * td, sp * ct * pd + cp * td, -st * pd + yd])
    wd = np.array([cp * ct * pdd - sp * tdd + pd * (-sp * ct * yd - cp * st * td) - cp * yd * td,
                   sp * ct * pdd + cp * tdd + pd * (cp * ct * yd - sp * st * td) - sp * yd * td,
                   -st * pdd + ydd - ct * td * pd])
    return w, wd


class WholeBodyModel:
    """pinocchio model and data of the robot with our index maps; one per WBIC (data is scratch).

    `update(q, v)` computes everything of one tick; the accessors then read it. All Jacobians are
    (3, nv) in G (LOCAL_WORLD_ALIGNED), all drifts (J_dot v) (3,) in G.
    """

    def __init__(self, robot: RobotModel):
        m = robot.pin_model
        self.model, self.data = m, m.createData()
        self.nq, self.nv = m.nq, m.nv
        joints = [m.joints[m.getJointId(n)] for n in robot.joint_names]  # FR, FL, HR, HL x abad, hip, knee, wheel
        self.v_joint = np.array([j.idx_v for j in joints])
        self.q_joint = np.array([j.idx_q for j in joints])
        self.v_leg = self.v_joint.reshape(4, 4)[:, :3].ravel()  # (12,) legs' joint velocity indices
        self.q_leg = self.q_joint.reshape(4, 4)[:, :3].ravel()
        self.v_wheel = self.v_joint[3::4]
        self.v_abad = self.v_joint[0::4]
        self._leg_rows = np.arange(4)
        self._zeros43 = np.zeros((4, 3))
        self._lower = np.tril_indices(m.nv, -1)
        self.q_wheel = self.q_joint[3::4]  # cos index; sin follows
        legs, (abad, _, _, wheel) = robot.legs, robot.params.joint_suffixes
        self.f_wheel = [m.getFrameId(f"{leg}_{wheel}_link") for leg in legs]
        self.f_abad = [m.getFrameId(f"{leg}_{abad}_link") for leg in legs]
        geom = robot.leg_geometry
        self.r, self.b = float(geom.r), float(geom.b_end)
        self._q0 = pin.neutral(m)
        self._zero = np.zeros(m.nv)
        self.R = np.eye(3)
        self.M = np.eye(m.nv)
        self.h = np.zeros(m.nv)

    def configuration(self, est: np.ndarray, q_leg: np.ndarray, qd_leg: np.ndarray,
                      wheel_rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pinocchio (q, v) from `estimated_state` (31) and the encoders (leg 12 + 12, wheel rates 4)."""
        q = self._q0.copy()
        qw, qx, qy, qz = est[QUATERNION]
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        q[0:3] = est[POSITION]
        q[3:7] = (qx / n, qy / n, qz / n, qw / n)  # pinocchio stores (x, y, z, w)
        q[self.q_leg] = q_leg
        v = np.zeros(self.nv)
        R = pin.Quaternion(qw / n, qx / n, qy / n, qz / n).toRotationMatrix()
        v[0:3] = R.T @ est[VELOCITY]  # the free flyer's linear velocity is in B
        v[3:6] = est[ANGULAR_VELOCITY_B]
        v[self.v_leg] = qd_leg
        v[self.v_wheel] = wheel_rate
        return q, v

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Kinematics (with zero-acceleration drift), Jacobians, mass matrix and bias of one tick."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, v, self._zero)
        pin.computeJointJacobians(m, d)  # uses the placements just computed
        pin.updateFramePlacements(m, d)
        self.R = d.oMi[1].rotation.copy()
        self.p_base = d.oMi[1].translation.copy()
        self.w_B = self.R @ v[3:6]
        self.v_G = self.R @ v[0:3]
        self._legs_batch(v)
        # CRBA fills the upper triangle; the solves below want the full matrix (rotor armature included).
        M = pin.crba(m, d, q).copy()
        M[self._lower] = M.T[self._lower]
        self.M = M
        self.h = pin.nonLinearEffects(m, d, q, v).copy()  # b + g of Eq. 3.11

    def _legs_batch(self, v: np.ndarray) -> None:
        """Both points of all four legs at once (batched: per-leg numpy calls cost 4x as much)."""
        m, d, R, w_B = self.model, self.data, self.R, self.w_B
        Jw = np.array([pin.getFrameJacobian(m, d, f, LWA) for f in self.f_wheel])  # (4, 6, nv)
        acc = [pin.getFrameClassicalAcceleration(m, d, f, LWA) for f in self.f_wheel]  # at qddot = 0
        a_lin = np.array([a.linear for a in acc])
        a_ang = np.array([a.angular for a in acc])
        c = np.array([d.oMf[f].translation for f in self.f_wheel])
        R_a = np.array([d.oMf[f].rotation for f in self.f_abad])
        x_a = R_a[:, :, 0]  # abad axes in G
        d_r = R_a[:, :, 2] * -self.r  # r R_abad (0, 0, -1): Eq. 4.4's r term in G
        d_b = self._zeros43 + R[:, 2] * -self.b  # -b_end z_B
        off = d_r + d_b
        w_w = Jw[:, 3:] @ v
        qd1 = v[self.v_abad][:, None]
        wB = self._zeros43 + w_B
        w_a = wB + qd1 * x_a  # the abad link turns with the body and about its axis
        # All cross products in two batched calls (each call costs the same for 4 or 20 rows).
        c1 = batch_cross(np.concatenate((a_ang, w_a, wB, d_r, wB)), np.concatenate((off, d_r, d_b, x_a, qd1 * x_a)))
        ang_off, wa_dr, wb_db, dr_xa, alpha_a = c1[0:4], c1[4:8], c1[8:12], c1[12:16], c1[16:20]
        c2 = batch_cross(np.concatenate((w_w, alpha_a, w_a, wB)), np.concatenate((wa_dr + wb_db, d_r, wa_dr, wb_db)))
        S = batch_skew(off)
        # Contact (tire material point at p_cp): v = v_c + w_wheel x off; drift with off's own rate.
        self._Jc = Jw[:, :3] - S @ Jw[:, 3:]
        self._dc = a_lin + ang_off + c2[0:4]
        # Foot (p_cp as a leg point): v = v_c + w_abad x d_r + w_B x d_b, w_abad = R w_B + x_a qd1.
        Jf = Jw[:, :3].copy()
        Jf[:, :, 3:6] -= S @ R
        Jf[self._leg_rows, :, self.v_abad] -= dr_xa
        self._Jf = Jf
        self._df = a_lin + c2[4:8] + c2[8:12] + c2[12:16]
        self._p = c + off

    def contact_point(self, i: int) -> np.ndarray:
        """p_cp of leg i in G (Eq. 4.4 mapped to G)."""
        return self._p[i]

    def contact_points(self, legs: list[int]) -> np.ndarray:
        """p_cp of several legs in G, (n, 3)."""
        return self._p[legs]

    def contact_jacobian(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(J_c (3, nv), J_c_dot v (3,)) of the tire's material point at p_cp (Eq. 3.11, 3.16, 3.17)."""
        return self._Jc[i], self._dc[i]

    def contact_jacobians(self, legs: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """`contact_jacobian` of several legs stacked: (3 n, nv), (3 n,)."""
        return self._Jc[legs].reshape(-1, self.nv), self._dc[legs].ravel()

    def foot_jacobians(self, legs: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """`foot_jacobian` of several legs stacked: (3 n, nv), (3 n,)."""
        return self._Jf[legs].reshape(-1, self.nv), self._df[legs].ravel()

    def foot_velocities(self, legs: list[int], v: np.ndarray) -> np.ndarray:
        """J_foot v of several legs, (n, 3); one product per leg, as the per-leg task had it
        (a stacked product may round differently)."""
        return np.array([self._Jf[i] @ v for i in legs])

    def foot_jacobian(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(J (3, nv), J_dot v (3,)) of p_cp as a point of the leg: the swing-foot task (Eq. 4.6 in G)."""
        return self._Jf[i], self._df[i]

    def orientation_jacobian(self) -> np.ndarray:
        """omega in G = R omega_B: (3, nv); its drift is zero."""
        J = np.zeros((3, self.nv))
        J[:, 3:6] = self.R
        return J

    def position_jacobian(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J, J_dot v) of the body origin in G: p_dot = R v_B, p_ddot = R (v_B_dot + w_B x v_B)."""
        J = np.zeros((3, self.nv))
        J[:, 0:3] = self.R
        return J, self.R @ cross(v[3:6], v[0:3])
