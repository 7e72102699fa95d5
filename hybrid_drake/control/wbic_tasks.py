"""The WBIC's robot quantities from pinocchio (thesis 3.2.1, 4.1, 4.2): configuration from the
`estimated_state` contract and the encoders, mass matrix, bias forces, contact and foot
Jacobians with their drift terms (the tasks of Eq. 3.18 are wbic_task_stack.py). pinocchio computes
the kinematics and dynamics; the arithmetic around it is kernels (model/jit.py) writing
into arrays held by `WholeBodyModel` (scratch of one tick: nothing survives into the next).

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

from hybrid_drake.model.estimated_state import EstimatedState, initial_estimate
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.layout import field_indices
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import quaternion_to_rotation

E = field_indices(EstimatedState)


@kernel
def configuration_into(est: np.ndarray, q_leg: np.ndarray, qd_leg: np.ndarray, wheel_rate: np.ndarray,
                       q0: np.ndarray, iq_leg: np.ndarray, iv_leg: np.ndarray, iv_wheel: np.ndarray,
                       q: np.ndarray, v: np.ndarray) -> None:
    """pinocchio (q, v) from `estimated_state` (31: p, v in G, quaternion (w, x, y, z), ..., omega in B)
    and the encoders (leg 12 + 12, wheel rates 4); q0 is the neutral configuration (wheels at 0)."""
    q[:] = q0
    qw, qx, qy, qz = est[E.qw], est[E.qx], est[E.qy], est[E.qz]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
    q[0], q[1], q[2] = est[E.x], est[E.y], est[E.z]
    q[3], q[4], q[5], q[6] = qx, qy, qz, qw  # pinocchio stores (x, y, z, w)
    for k in range(12):
        q[iq_leg[k]] = q_leg[k]
    v[:] = 0.0
    R = quaternion_to_rotation((qw, qx, qy, qz))
    for i in range(3):  # the free flyer's linear velocity is in B: R^T v_G
        v[i] = R[0, i] * est[E.vx] + R[1, i] * est[E.vy] + R[2, i] * est[E.vz]
        v[3 + i] = est[E.wx_B + i]
    for k in range(12):
        v[iv_leg[k]] = qd_leg[k]
    for k in range(4):
        v[iv_wheel[k]] = wheel_rate[k]


@kernel
def _cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    a0, a1, a2, b0, b1, b2 = a[0], a[1], a[2], b[0], b[1], b[2]
    out[0], out[1], out[2] = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@kernel
def wheel_frames_into(J: np.ndarray, dJ: np.ndarray, support: np.ndarray, c: np.ndarray, v: np.ndarray,
                      Jw: np.ndarray, acc: np.ndarray) -> None:
    """The wheel frames' Jacobians Jw (4, 6, nv) in LOCAL_WORLD_ALIGNED at their centres c (4, 3) and
    their classical accelerations at qddot = 0, acc (4, 6: linear, angular), from pinocchio's world
    Jacobian J and its time variation dJ (6, nv; computeJointJacobiansTimeVariation), masked by each
    wheel's support columns (4, nv). World twists are at the origin: a point p moves at v_o + w x p,
    and accelerates at a_o + alpha x p + w x v_p (what getFrameJacobian and
    getFrameClassicalAcceleration return, to rounding)."""
    nv = v.shape[0]
    for i in range(4):
        p0, p1, p2 = c[i, 0], c[i, 1], c[i, 2]
        vl0 = vl1 = vl2 = w0 = w1 = w2 = 0.0
        a0 = a1 = a2 = al0 = al1 = al2 = 0.0
        for j in range(nv):
            if support[i, j] == 0.0:
                for k in range(6):
                    Jw[i, k, j] = 0.0
                continue
            x0, x1, x2 = J[3, j], J[4, j], J[5, j]
            l0 = J[0, j] + (x1 * p2 - x2 * p1)
            l1 = J[1, j] + (x2 * p0 - x0 * p2)
            l2 = J[2, j] + (x0 * p1 - x1 * p0)
            Jw[i, 0, j], Jw[i, 1, j], Jw[i, 2, j] = l0, l1, l2
            Jw[i, 3, j], Jw[i, 4, j], Jw[i, 5, j] = x0, x1, x2
            vj = v[j]
            vl0 += l0 * vj
            vl1 += l1 * vj
            vl2 += l2 * vj
            w0 += x0 * vj
            w1 += x1 * vj
            w2 += x2 * vj
            a0 += dJ[0, j] * vj
            a1 += dJ[1, j] * vj
            a2 += dJ[2, j] * vj
            al0 += dJ[3, j] * vj
            al1 += dJ[4, j] * vj
            al2 += dJ[5, j] * vj
        acc[i, 0] = a0 + (al1 * p2 - al2 * p1) + (w1 * vl2 - w2 * vl1)
        acc[i, 1] = a1 + (al2 * p0 - al0 * p2) + (w2 * vl0 - w0 * vl2)
        acc[i, 2] = a2 + (al0 * p1 - al1 * p0) + (w0 * vl1 - w1 * vl0)
        acc[i, 3], acc[i, 4], acc[i, 5] = al0, al1, al2


@kernel
def legs_into(R: np.ndarray, v: np.ndarray, Jw: np.ndarray, acc: np.ndarray, c: np.ndarray, R_a: np.ndarray,
              r: float, b: float, iv_abad: np.ndarray, w_B: np.ndarray, tmp: np.ndarray, Jc: np.ndarray,
              dc: np.ndarray, Jf: np.ndarray, df: np.ndarray, p: np.ndarray) -> None:
    """Both points of the four legs (Eq. 4.4, 4.6 in G) from the wheel frames' LWA Jacobians Jw (4, 6, nv),
    classical accelerations at qddot = 0 acc (4, 6: linear, angular), centres c (4, 3) and the abad
    links' rotations R_a (4, 3, 3): contact Jc (4, 3, nv) with drift dc (4, 3), foot Jf, df, and p_cp (4, 3).
    w_B: the body rate in G (R omega_B); tmp (12, 3) scratch."""
    nv = v.shape[0]
    d_r, d_b, off, x_a, w_a, qx = tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5]
    a_lin, a_ang, w_w, t0, t1, t2 = tmp[6], tmp[7], tmp[8], tmp[9], tmp[10], tmp[11]
    for i in range(4):
        qd1 = v[iv_abad[i]]
        for k in range(3):
            x_a[k] = R_a[i, k, 0]  # abad axis in G
            d_r[k] = R_a[i, k, 2] * -r  # r R_abad (0, 0, -1): Eq. 4.4's r term in G
            d_b[k] = R[k, 2] * -b  # -b_end z_B
            off[k] = d_r[k] + d_b[k]
            qx[k] = qd1 * x_a[k]
            w_a[k] = w_B[k] + qx[k]  # the abad link turns with the body and about its axis
            a_lin[k] = acc[i, k]
            a_ang[k] = acc[i, 3 + k]
            s = 0.0
            for j in range(nv):
                s += Jw[i, 3 + k, j] * v[j]
            w_w[k] = s
        # Contact (tire material point at p_cp): v = v_c + w_wheel x off; drift with off's own rate:
        # a_c + alpha x off + w_wheel x (w_a x d_r + w_B x d_b).
        _cross_into(w_a, d_r, t0)  # wa_dr
        _cross_into(w_B, d_b, t1)  # wb_db
        for k in range(3):
            t2[k] = t0[k] + t1[k]
        _cross_into(w_w, t2, t2)
        _cross_into(a_ang, off, w_w)  # w_w is free now: alpha x off
        for k in range(3):
            dc[i, k] = a_lin[k] + w_w[k] + t2[k]
            p[i, k] = c[i, k] + off[k]
        for j in range(nv):  # Jc = J_lin - [off]x J_ang
            j0, j1, j2 = Jw[i, 3, j], Jw[i, 4, j], Jw[i, 5, j]
            Jc[i, 0, j] = Jw[i, 0, j] - (-off[2] * j1 + off[1] * j2)
            Jc[i, 1, j] = Jw[i, 1, j] - (off[2] * j0 - off[0] * j2)
            Jc[i, 2, j] = Jw[i, 2, j] - (-off[1] * j0 + off[0] * j1)
            for k in range(3):
                Jf[i, k, j] = Jw[i, k, j]
        # Foot (p_cp as a leg point): v = v_c + w_abad x d_r + w_B x d_b, w_abad = R w_B + x_a qd1.
        for k in range(3):  # [off]x R on the base's angular columns
            r0, r1, r2 = R[0, k], R[1, k], R[2, k]
            Jf[i, 0, 3 + k] -= -off[2] * r1 + off[1] * r2
            Jf[i, 1, 3 + k] -= off[2] * r0 - off[0] * r2
            Jf[i, 2, 3 + k] -= -off[1] * r0 + off[0] * r1
        _cross_into(d_r, x_a, w_w)  # dr_xa
        for k in range(3):
            Jf[i, k, iv_abad[i]] -= w_w[k]
        # Drift: a_c + (w_B x qd1 x_a) x d_r + w_a x (w_a x d_r) + w_B x (w_B x d_b).
        _cross_into(w_B, qx, w_w)  # alpha_a
        _cross_into(w_w, d_r, a_ang)
        _cross_into(w_a, t0, w_w)
        _cross_into(w_B, t1, t2)
        for k in range(3):
            df[i, k] = a_lin[k] + a_ang[k] + w_w[k] + t2[k]


class WholeBodyModel:
    """pinocchio model and data of the robot with our index maps; one per WBIC (data is scratch).

    `update(q, v)` computes everything of one tick into this object's arrays; the accessors then
    read them (views, valid until the next update). All Jacobians are (3, nv) in G
    (LOCAL_WORLD_ALIGNED), all drifts (J_dot v) (3,) in G.
    """

    def __init__(self, robot: RobotModel):
        m = robot.pin_model
        self.model, self.data = m, m.createData()
        self.nq, self.nv = m.nq, m.nv
        joints = [m.joints[m.getJointId(n)] for n in robot.joint_names]  # FR, FL, HR, HL x abad, hip, knee, wheel
        self.v_joint = np.array([j.idx_v for j in joints], dtype=np.int64)
        self.q_joint = np.array([j.idx_q for j in joints], dtype=np.int64)
        self.v_leg = np.ascontiguousarray(self.v_joint.reshape(4, 4)[:, :3].ravel())  # (12,) legs' v indices
        self.q_leg = np.ascontiguousarray(self.q_joint.reshape(4, 4)[:, :3].ravel())
        self.v_wheel = np.ascontiguousarray(self.v_joint[3::4])
        self.v_abad = np.ascontiguousarray(self.v_joint[0::4])
        self.q_wheel = self.q_joint[3::4]  # cos index; sin follows
        legs, (abad, _, _, wheel) = robot.legs, robot.params.joint_suffixes
        self.f_wheel = [m.getFrameId(f"{leg}_{wheel}_link") for leg in legs]
        self.f_abad = [m.getFrameId(f"{leg}_{abad}_link") for leg in legs]
        # The links' frames sit on their joints (URDF): their placements are the joints' (oMi).
        if not all(m.frames[f].placement.isIdentity() for f in self.f_wheel + self.f_abad):
            raise ValueError("wheel and abad link frames must coincide with their joints")
        self._j_wheel = [m.frames[f].parentJoint for f in self.f_wheel]
        # The abad axis (x) and the hip axis (the abad link's y, up to sign) as J columns: R_abad from J.
        hips = [m.joints[m.getJointId(n)] for n in robot.joint_names[1::4]]
        signs = [float(h.extract().axis[1]) for h in hips]
        if not all(abs(sgn) == 1.0 for sgn in signs) or any(h.shortname() != "JointModelRevoluteUnaligned"
                                                             for h in hips):
            raise ValueError("the hip joints must turn about the abad link's y axis")
        self._hip_axis = np.array([[h.idx_v, sgn] for h, sgn in zip(hips, signs, strict=True)])  # column, sign
        self._support = np.zeros((4, m.nv))  # 1 on the columns that move each wheel (free flyer and its leg)
        for i, j in enumerate(self._j_wheel):
            for k in m.supports[j][1:]:
                self._support[i, m.joints[k].idx_v:m.joints[k].idx_v + m.joints[k].nv] = 1.0
        geom = robot.leg_geometry
        self.r, self.b = float(geom.r), float(geom.b_end)
        self._q0 = pin.neutral(m)
        nv = m.nv
        self.R, self.p_base, self.w_B, self.v_G = np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)
        self.M, self.h = np.eye(nv), np.zeros(nv)
        self._Jw, self._acc = np.zeros((4, 6, nv)), np.zeros((4, 6))
        self._c, self._R_a = np.zeros((4, 3)), np.zeros((4, 3, 3))
        self._Jc, self._dc = np.zeros((4, 3, nv)), np.zeros((4, 3))
        self._Jf, self._df = np.zeros((4, 3, nv)), np.zeros((4, 3))
        self._p, self._tmp = np.zeros((4, 3)), np.zeros((12, 3))
        self.q, self.v = self._q0.copy(), np.zeros(nv)  # the tick's configuration (`configuration_into`)
        warm_up((configuration_into, (initial_estimate(), np.zeros(12), np.zeros(12),
                                      np.zeros(4), self._q0, self.q_leg, self.v_leg, self.v_wheel, self.q, self.v)))
        self.update(self.q, self.v)

    def configuration(self, est: np.ndarray, q_leg: np.ndarray, qd_leg: np.ndarray,
                      wheel_rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pinocchio (q, v), new arrays, from `estimated_state` (31) and the encoders (leg 12 + 12,
        wheel rates 4). The 500 Hz path uses `configuration_into` on `self.q`, `self.v`."""
        q, v = np.empty(self.nq), np.empty(self.nv)
        configuration_into(*(np.ascontiguousarray(a, dtype=float) for a in (est, q_leg, qd_leg, wheel_rate)),
                           self._q0, self.q_leg, self.v_leg, self.v_wheel, q, v)
        return q, v

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Kinematics (with zero-acceleration drift), Jacobians, mass matrix and bias of one tick."""
        m, d = self.model, self.data
        pin.computeJointJacobiansTimeVariation(m, d, q, v)  # placements, J and dJ in the world frame
        pin.updateFramePlacements(m, d)  # keeps data.oMf current for callers that read it
        oMi, c = d.oMi, self._c
        for i in range(4):
            c[i] = oMi[self._j_wheel[i]].translation
        # CRBA fills the upper triangle (rotor armature included); nle is b + g of Eq. 3.11.
        whole_body_into(q, v, d.J, d.dJ, pin.crba(m, d, q), pin.nonLinearEffects(m, d, q, v), self._support,
                        self.v_abad, self._hip_axis, c, self.r, self.b, self._tmp, self.R, self.p_base, self.w_B,
                        self.v_G, self.M, self.h, self._R_a, self._Jw, self._acc, self._Jc, self._dc, self._Jf,
                        self._df, self._p)

    def contact_point(self, i: int) -> np.ndarray:
        """p_cp of leg i in G (Eq. 4.4 mapped to G)."""
        return self._p[i]

    def contact_jacobian(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(J_c (3, nv), J_c_dot v (3,)) of the tire's material point at p_cp (Eq. 3.11, 3.16, 3.17)."""
        return self._Jc[i], self._dc[i]

    def contact_jacobians(self, legs: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """`contact_jacobian` of several legs stacked: (3 n, nv), (3 n,)."""
        return self._Jc[legs].reshape(-1, self.nv), self._dc[legs].ravel()

    def foot_jacobian(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(J (3, nv), J_dot v (3,)) of p_cp as a point of the leg: the swing-foot task (Eq. 4.6 in G)."""
        return self._Jf[i], self._df[i]


@kernel
def finish_update(M_upper: np.ndarray, nle: np.ndarray, v: np.ndarray, R: np.ndarray, M: np.ndarray,
                  h: np.ndarray, w_B: np.ndarray, v_G: np.ndarray) -> None:
    """M full from CRBA's upper triangle, h = b + g, and the body's rate and velocity in G."""
    n = M.shape[0]
    for i in range(n):
        h[i] = nle[i]
        for j in range(i, n):
            M[i, j] = M_upper[i, j]
            M[j, i] = M_upper[i, j]
    for k in range(3):
        w_B[k] = R[k, 0] * v[3] + R[k, 1] * v[4] + R[k, 2] * v[5]
        v_G[k] = R[k, 0] * v[0] + R[k, 1] * v[1] + R[k, 2] * v[2]


@kernel
def whole_body_into(q: np.ndarray, v: np.ndarray, J: np.ndarray, dJ: np.ndarray, M_upper: np.ndarray,
                    nle: np.ndarray, support: np.ndarray, iv_abad: np.ndarray, hip_axis: np.ndarray, c: np.ndarray,
                    r: float,
                    b: float, tmp: np.ndarray, R: np.ndarray, p_base: np.ndarray, w_B: np.ndarray, v_G: np.ndarray,
                    M: np.ndarray, h: np.ndarray, R_a: np.ndarray, Jw: np.ndarray, acc: np.ndarray, Jc: np.ndarray,
                    dc: np.ndarray, Jf: np.ndarray, df: np.ndarray, p: np.ndarray) -> None:
    """Everything of `WholeBodyModel.update` after pinocchio: the base pose from q (pinocchio's own
    formula: the free flyer's translation and quaternion as stored), the abad links' rotations from
    J columns of the abad (x) and hip joints (the link's y: hip_axis (4, 2) holds the hip's column and
    its axis's sign along y), M, h, the body's velocities in G, the wheel frames (`wheel_frames_into`) and both points
    of every leg (`legs_into`)."""
    p_base[0], p_base[1], p_base[2] = q[0], q[1], q[2]
    R[:, :] = quaternion_to_rotation((q[6], q[3], q[4], q[5]))
    for i in range(4):
        ja, jh, sgn = iv_abad[i], int(hip_axis[i, 0]), hip_axis[i, 1]
        x0, x1, x2 = J[3, ja], J[4, ja], J[5, ja]
        y0, y1, y2 = J[3, jh] / sgn, J[4, jh] / sgn, J[5, jh] / sgn
        R_a[i, 0, 0], R_a[i, 1, 0], R_a[i, 2, 0] = x0, x1, x2
        R_a[i, 0, 1], R_a[i, 1, 1], R_a[i, 2, 1] = y0, y1, y2
        R_a[i, 0, 2], R_a[i, 1, 2], R_a[i, 2, 2] = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    finish_update(M_upper, nle, v, R, M, h, w_B, v_G)
    wheel_frames_into(J, dJ, support, c, v, Jw, acc)
    legs_into(R, v, Jw, acc, c, R_a, r, b, iv_abad, w_B, tmp, Jc, dc, Jf, df, p)
