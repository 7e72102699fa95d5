"""The whole-body kinematic model of thesis 5.4.1, compiled (hybrid_drake/model/jit.py): the single
rigid body the MPC uses at each step of the horizon. For every step k, the planned foot positions
P_ref (relative to the body origin, G axes: frame R) are rotated into B by the planned orientation
theta_k and shifted into each hip frame; the wheel-aware inverse kinematics (Eq. 4.4 inverted) gives
the leg joint angles; the links' inertias, placed by forward kinematics with the base at identity,
sum to the composite rigid body in B. Out come the effective mass m_k, the CoM offset p_k^CoM in B and
the composite inertia B_I_k about that CoM. A wheel in contact rolls on the ground and does not move
with the body, so its link's mass and inertia are left out for the legs in contact (5.4.1).

`WholeBodyKernel` packs, once, what the kernel reads from the pinocchio model: for each of our legs
(FR, FL, HR, HL) its four links (abad, hip, knee, wheel) as joint placement, joint axis and spatial
inertia, and the base's inertia. The kernel then does the forward kinematics itself and sums the
links' inertias instead of calling pinocchio per step (issue 10: ten pinocchio calls a tick cost more
than the whole compiled pass). tests/test_mpc_kernels.py checks it against pinocchio's crba,
centerOfMass and ccrba, tests/test_mpc.py against the URDF's links summed by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_drake.control.mpc_kernels import matmul3, rotate3
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.robot_model import RobotModel

LINKS = 4  # abad, hip, knee, wheel (the wheel last: left out for a leg in contact, 5.4.1)
# A leg's packed geometry (WholeBodyKernel.geom): hip offset in B (3), l1, l2, l3, wheel radius r, b_end.
GEO_HIP, GEO_L1, GEO_L2, GEO_L3, GEO_R, GEO_B_END = 0, 3, 4, 5, 6, 7
# A body's packed inertia (`_pack_inertia`): mass, CoM in the body frame (3), inertia about the CoM.
IN_MASS, IN_COM, IN_XX, IN_XY, IN_YY, IN_XZ, IN_YZ, IN_ZZ = 0, 1, 4, 5, 6, 7, 8, 9
BASE_JOINT = 1  # pinocchio's joint 0 is the universe; the floating base is the first joint


@dataclass
class BodyModel:
    """The whole-body model over the horizon (5.4.1), arrays over the N steps."""

    mass: np.ndarray  # (N,) effective mass m_k, kg
    com: np.ndarray  # (N, 3) CoM offset from the body origin in B, m
    inertia: np.ndarray  # (N, 3, 3) composite inertia about the CoM in B, kg m^2
    q: np.ndarray  # (N, 4, 3) leg joint angles from the inverse kinematics, rad
    reachable: np.ndarray  # (N, 4) False where a planned foot was out of reach (clamped)
    R: np.ndarray  # (N, 3, 3) G_R_B of the planned orientations (Eq. 4.1), reused by the dynamics


@kernel
def _axis_rotation(axis: np.ndarray, angle: float, out: np.ndarray) -> None:
    """Rodrigues into out (3, 3): the rotation by `angle` about the unit `axis` (a revolute joint)."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    out[0, 0], out[0, 1], out[0, 2] = c + x * x * t, x * y * t - z * s, x * z * t + y * s
    out[1, 0], out[1, 1], out[1, 2] = y * x * t + z * s, c + y * y * t, y * z * t - x * s
    out[2, 0], out[2, 1], out[2, 2] = z * x * t - y * s, z * y * t + x * s, c + z * z * t


@kernel
def leg_ik(p: np.ndarray, l1: float, l2: float, l3: float, r: float, b_end: float) -> tuple[float, float, float, bool]:
    """Inverse of Eq. 4.4 for one leg, hip-frame point p (3): (q1, q2, q3, reachable), the scalar form
    of model/kinematics.py `inverse_kinematics` (same knee branch, same clamping)."""
    y, zp = p[1], p[2] + b_end
    h_sq = y * y + zp * zp - l1 * l1
    ok = h_sq > (r + 1e-6) ** 2
    h = math.sqrt(max(h_sq, (r + 1e-6) ** 2))
    q1 = math.atan2(zp, y) - math.atan2(-h, l1)
    q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
    x, d = p[0], h - r
    cos3 = (x * x + d * d - l2 * l2 - l3 * l3) / (2 * l2 * l3)
    ok = ok and abs(cos3) <= 1.0
    q3 = math.acos(min(max(cos3, -1.0), 1.0))
    q2 = math.atan2(x, d) - math.atan2(l3 * math.sin(q3), l2 + l3 * math.cos(q3))
    return q1, q2, q3, ok


@kernel
def whole_body(theta: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray, geom: np.ndarray, link_rot: np.ndarray,
               link_pos: np.ndarray, link_axis: np.ndarray, link_inertia: np.ndarray, base_inertia: np.ndarray):
    """5.4.1 at every step: (R (N, 3, 3), q (N, 4, 3), reachable (N, 4) as 1/0, mass (N,), com (N, 3) in B,
    inertia (N, 3, 3) about the CoM in B). theta (N, 3), p_ref (N, 4, 3) feet in R, s_ref (N, 4).

    R = rotation_rpy(theta_k) (Eq. 4.1); feet into B (p_B = R^T p_ref) and each hip frame; the inverse
    of Eq. 4.4 (`leg_ik`); forward kinematics of the links with the base at identity; the links'
    inertias summed about the base origin and shifted to the CoM (parallel axes), the wheels of legs
    in contact left out. geom (4, 8): each leg's GEO_* fields; link_rot (4, 4, 3, 3) / link_pos (4, 4, 3)
    / link_axis (4, 4, 3): joint placement in the parent and joint axis; link_inertia (4, 4, 10) and
    base_inertia (10): the IN_* fields."""
    n = theta.shape[0]
    R = np.empty((n, 3, 3))
    q = np.empty((n, 4, 3))
    ok = np.empty((n, 4))
    mass = np.empty(n)
    com = np.empty((n, 3))
    inertia = np.empty((n, 3, 3))
    rot, tmp, joint = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    pos, p_hip, h = np.empty(3), np.empty(3), np.empty(3)
    Io = np.empty((3, 3))
    angles = np.zeros(LINKS)  # the wheel stays at zero angle (its inertia is symmetric)
    for k in range(n):
        cr, sr = math.cos(theta[k, 0]), math.sin(theta[k, 0])
        cp, sp = math.cos(theta[k, 1]), math.sin(theta[k, 1])
        cy, sy = math.cos(theta[k, 2]), math.sin(theta[k, 2])
        Rk = R[k]
        Rk[0, 0], Rk[0, 1], Rk[0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        Rk[1, 0], Rk[1, 1], Rk[1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        Rk[2, 0], Rk[2, 1], Rk[2, 2] = -sp, cp * sr, cp * cr
        h[:] = 0.0
        Io[:, :] = 0.0
        rot[:, :] = 0.0
        rot[0, 0] = rot[1, 1] = rot[2, 2] = 1.0
        pos[:] = 0.0
        m_tot = _add_body(base_inertia, rot, pos, h, Io)
        for leg in range(4):
            for i in range(3):  # R^T p_ref, relative to the hip
                p_hip[i] = Rk[0, i] * p_ref[k, leg, 0] + Rk[1, i] * p_ref[k, leg, 1] + Rk[2, i] * p_ref[k, leg, 2] \
                    - geom[leg, GEO_HIP + i]
            q1, q2, q3, reach = leg_ik(p_hip, geom[leg, GEO_L1], geom[leg, GEO_L2], geom[leg, GEO_L3], geom[leg, GEO_R],
                                       geom[leg, GEO_B_END])
            q[k, leg, 0], q[k, leg, 1], q[k, leg, 2] = q1, q2, q3
            ok[k, leg] = 1.0 if reach else 0.0
            angles[0], angles[1], angles[2] = q1, q2, q3
            links = LINKS - 1 if s_ref[k, leg] > 0.5 else LINKS
            rot[:, :] = 0.0
            rot[0, 0] = rot[1, 1] = rot[2, 2] = 1.0
            pos[:] = 0.0
            for i in range(links):
                lp = link_pos[leg, i]
                for a in range(3):
                    pos[a] += rot[a, 0] * lp[0] + rot[a, 1] * lp[1] + rot[a, 2] * lp[2]
                matmul3(rot, link_rot[leg, i], tmp)
                _axis_rotation(link_axis[leg, i], angles[i], joint)
                matmul3(tmp, joint, rot)
                m_tot += _add_body(link_inertia[leg, i], rot, pos, h, Io)
        mass[k] = m_tot
        c0, c1, c2 = h[0] / m_tot, h[1] / m_tot, h[2] / m_tot
        com[k, 0], com[k, 1], com[k, 2] = c0, c1, c2
        cc = c0 * c0 + c1 * c1 + c2 * c2
        for a in range(3):  # I_com = I_origin - m (|c|^2 I - c c^T)
            for b in range(3):
                inertia[k, a, b] = Io[a, b] - m_tot * ((cc if a == b else 0.0) - com[k, a] * com[k, b])
    return R, q, ok, mass, com, inertia


@kernel
def _add_body(inertial: np.ndarray, rot: np.ndarray, pos: np.ndarray, h: np.ndarray, Io: np.ndarray) -> float:
    """Adds one body at pose (rot, pos) in B to h (sum of m c) and Io (inertia about the origin,
    parallel-axis theorem); returns its mass. inertial: mass, CoM in the body frame (3), inertia
    about the CoM (xx, xy, yy, xz, yz, zz)."""
    m = inertial[IN_MASS]
    r0, r1, r2 = rotate3(rot, inertial[IN_COM:IN_COM + 3])
    c = (pos[0] + r0, pos[1] + r1, pos[2] + r2)
    for a in range(3):
        h[a] += m * c[a]
    xx, xy, yy = inertial[IN_XX], inertial[IN_XY], inertial[IN_YY]
    xz, yz, zz = inertial[IN_XZ], inertial[IN_YZ], inertial[IN_ZZ]
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    for a in range(3):
        # (rot L)[a, :] with L the local inertia, then times rot^T
        r0 = rot[a, 0] * xx + rot[a, 1] * xy + rot[a, 2] * xz
        r1 = rot[a, 0] * xy + rot[a, 1] * yy + rot[a, 2] * yz
        r2 = rot[a, 0] * xz + rot[a, 1] * yz + rot[a, 2] * zz
        for b in range(3):
            Io[a, b] += r0 * rot[b, 0] + r1 * rot[b, 1] + r2 * rot[b, 2] \
                + m * ((cc if a == b else 0.0) - c[a] * c[b])
    return m


class WholeBodyKernel:
    """The pinocchio model's leg links packed for `whole_body` (see the module docstring)."""

    def __init__(self, robot: RobotModel):
        model = robot.pin_model
        geom = robot.leg_geometry
        self.geom = np.ascontiguousarray(np.column_stack([geom.hip_offsets, geom.l1, geom.l2, geom.l3,
                                                          np.full(4, geom.r), np.full(4, geom.b_end)]))
        self.link_rot = np.zeros((4, LINKS, 3, 3))
        self.link_pos = np.zeros((4, LINKS, 3))
        self.link_axis = np.zeros((4, LINKS, 3))
        self.link_inertia = np.zeros((4, LINKS, 10))
        names = np.reshape(robot.leg_joint_names, (4, 3))
        for leg in range(4):
            joints = [model.getJointId(n) for n in names[leg]] + [model.getJointId(robot.wheel_joint_names[leg])]
            for i, jid in enumerate(joints):
                assert model.parents[jid] == (BASE_JOINT if i == 0 else joints[i - 1]), "a leg is a chain off the base"
                placement = model.jointPlacements[jid]
                self.link_rot[leg, i] = placement.rotation
                self.link_pos[leg, i] = placement.translation
                self.link_axis[leg, i] = _joint_axis(model, jid)
                self.link_inertia[leg, i] = _pack_inertia(model.inertias[jid])
        self.base_inertia = _pack_inertia(model.inertias[BASE_JOINT])
        n = 2
        warm_up((whole_body, (np.zeros((n, 3)), np.zeros((n, 4, 3)) + [0.0, 0.0, -0.3], np.ones((n, 4)),
                              *self.constants())))

    def constants(self) -> tuple[np.ndarray, ...]:
        """The packed model arguments of `whole_body`, after theta, p_ref and s_ref."""
        return self.geom, self.link_rot, self.link_pos, self.link_axis, self.link_inertia, self.base_inertia

    def compute(self, theta: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray) -> BodyModel:
        """The model of 5.4.1 at each step (`whole_body`): theta (N, 3) the planned orientations, p_ref
        (N, 4, 3) feet in R, s_ref (N, 4) contact (1) or swing (0); float64 C-contiguous writeable
        arrays (anything else is another compiled signature)."""
        R, q, ok, mass, com, inertia = whole_body(theta, p_ref, s_ref, *self.constants())
        return BodyModel(mass, com, inertia, q, ok > 0.5, R)


def _joint_axis(model: pin.Model, jid: int) -> np.ndarray:
    """A revolute joint's unit axis in its own frame, from pinocchio's forward kinematics with that
    joint at 1 rad (any revolute type: RX, unaligned, unbounded)."""
    joint = model.joints[jid]
    q = pin.neutral(model)
    if joint.nq == 2:  # unbounded revolute: (cos, sin)
        q[joint.idx_q:joint.idx_q + 2] = math.cos(1.0), math.sin(1.0)
    else:
        q[joint.idx_q] = 1.0
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    placement = model.jointPlacements[jid]
    motion = placement.actInv(data.liMi[jid])
    axis = pin.log3(motion.rotation)
    assert joint.nv == 1 and abs(np.linalg.norm(axis) - 1.0) < 1e-9 and np.allclose(motion.translation, 0.0)
    return axis


def _pack_inertia(inertia: pin.Inertia) -> np.ndarray:
    """mass, lever (3), inertia about the CoM (xx, xy, yy, xz, yz, zz) of a pinocchio inertia."""
    i = inertia.inertia
    return np.array([inertia.mass, *inertia.lever, i[0, 0], i[0, 1], i[1, 1], i[0, 2], i[1, 2], i[2, 2]])
