"""Whole-body kinematic model of thesis 5.4.1: the single rigid body the MPC uses at each step.

For every step k of the horizon: the planned foot positions P_ref (relative to the body origin,
G axes: frame R) are rotated into B by the planned orientation theta_k and shifted into each hip
frame; the wheel-aware inverse kinematics (Eq. 4.4 inverted) gives the leg joint angles; pinocchio
then computes the composite rigid-body inertia of the robot with its base at identity, i.e. in B.
Out come the effective mass m_k, the CoM offset p_k^CoM in B and the composite inertia B_I_k about
that CoM. A wheel in contact rolls on the ground and does not move with the body, so its link's
mass and inertia are left out for the legs in contact (5.4.1).

Leaving the wheel out is done by sixteen copies of the pinocchio model, one per contact
combination of the four legs, with the in-contact wheel links' inertias set to zero: each step is
then one pinocchio call, and nothing is subtracted at run time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_drake.model.kinematics import LegGeometry, inverse_kinematics
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import rotation_rpy_batch

N_LEGS = 4


def contact_index(s: np.ndarray) -> np.ndarray:
    """Contact combination code of each row of s (..., 4): sum of 2^leg over the legs in contact."""
    return (np.asarray(s) > 0.5) @ (1 << np.arange(N_LEGS))


@dataclass
class BodyModel:
    """The whole-body model over the horizon (5.4.1), arrays over the N steps."""

    mass: np.ndarray  # (N,) effective mass m_k, kg
    com: np.ndarray  # (N, 3) CoM offset from the body origin in B, m
    inertia: np.ndarray  # (N, 3, 3) composite inertia about the CoM in B, kg m^2
    q: np.ndarray  # (N, 4, 3) leg joint angles from the inverse kinematics, rad
    reachable: np.ndarray  # (N, 4) False where a planned foot was out of reach (clamped)
    R: np.ndarray  # (N, 3, 3) G_R_B of the planned orientations (Eq. 4.1), reused by the dynamics


class WholeBodyModel:
    """Effective mass, CoM and composite inertia over the horizon from pinocchio (5.4.1).

    Everything that does not depend on the plan is prepared here: the sixteen per-contact-pattern
    pinocchio models and their data, the joint indices, a LegGeometry tiled over the horizon (so the
    IK runs once over N x 4 legs) and the output arrays. `compute` reuses those arrays, so a result
    is valid until the next call (copy it to keep it).
    """

    def __init__(self, robot: RobotModel, horizon: int):
        self.horizon = horizon
        geom = robot.leg_geometry
        self.geom = geom
        self._geom_tiled = LegGeometry(np.tile(geom.hip_offsets, (horizon, 1)), np.tile(geom.l1, horizon),
                                       np.tile(geom.l2, horizon), np.tile(geom.l3, horizon), geom.a_end, geom.b_end)
        base = robot.pin_model
        self._q_index = np.array([base.joints[base.getJointId(n)].idx_q for n in robot.leg_joint_names])
        wheel_ids = [base.getJointId(n) for n in robot.wheel_joint_names]
        self.wheel_mass = np.array([base.inertias[j].mass for j in wheel_ids])
        self.total_mass = float(pin.computeTotalMass(base))
        self._models, self._datas = [], []
        for code in range(1 << N_LEGS):
            model = pin.Model(base)
            for leg, jid in enumerate(wheel_ids):
                if code >> leg & 1:
                    model.inertias[jid] = pin.Inertia.Zero()
            self._models.append(model)
            self._datas.append(model.createData())
        self._q = pin.neutral(base)  # identity base, wheels at zero angle (their inertia is symmetric)
        self._params = np.zeros((horizon, 10))
        self._mass = np.zeros(horizon)
        self._com = np.zeros((horizon, 3))
        self._inertia = np.zeros((horizon, 3, 3))
        self._eye = np.eye(3)

    def contact_mass(self, s: np.ndarray) -> np.ndarray:
        """Effective mass for contact rows s (..., 4): the total less the in-contact wheels, kg."""
        return self.total_mass - (np.asarray(s) > 0.5) @ self.wheel_mass

    def joint_angles(self, R: np.ndarray, p_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Leg joint angles (N, 4, 3) for feet p_ref (N, 4, 3) in R at orientations G_R_B (N, 3, 3).

        p_B = R(theta_k)^T p_ref (Eq. 4.1), then relative to each abad joint (the hip frame of
        kinematics.py), then the inverse of Eq. 4.4, all N x 4 legs in one call.
        """
        p_B = np.einsum("nji,nlj->nli", R, p_ref)
        p_hip = p_B.reshape(-1, 3) - self._geom_tiled.hip_offsets
        q, ok = inverse_kinematics(self._geom_tiled, p_hip)
        return q.reshape(self.horizon, N_LEGS, 3), ok.reshape(self.horizon, N_LEGS)

    def compute(self, theta: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray) -> BodyModel:
        """The model of 5.4.1 at each step: theta (N, 3) planned orientations, p_ref (N, 4, 3) feet in
        R, s_ref (N, 4) contact (1) or swing (0)."""
        R = rotation_rpy_batch(theta)
        q, ok = self.joint_angles(R, p_ref)
        codes = contact_index(s_ref)
        qv, idx, params = self._q, self._q_index, self._params
        for k in range(self.horizon):
            model, data = self._models[codes[k]], self._datas[codes[k]]
            qv[idx] = q[k].ravel()
            # oYcrb[0], the whole tree's inertia in the base (= world) frame; ccrba is the cheapest
            # pinocchio call that fills it (1.5 us, against 2 us for crba in the world convention).
            pin.computeCentroidalMap(model, data, qv)
            params[k] = data.oYcrb[0].toDynamicParameters()
        return self._from_params(params, q, ok, R)

    def _from_params(self, params: np.ndarray, q: np.ndarray, ok: np.ndarray, R: np.ndarray) -> BodyModel:
        """Mass, CoM and inertia about the CoM from pinocchio's dynamic parameters
        (m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz about the frame origin): the parallel-axis theorem."""
        m = self._mass
        m[:] = params[:, 0]
        c = self._com
        np.divide(params[:, 1:4], m[:, None], out=c)
        inertia = self._inertia
        ixx, ixy, iyy, ixz, iyz, izz = (params[:, 4 + i] for i in range(6))
        inertia[:, 0, 0], inertia[:, 1, 1], inertia[:, 2, 2] = ixx, iyy, izz
        inertia[:, 0, 1] = inertia[:, 1, 0] = ixy
        inertia[:, 0, 2] = inertia[:, 2, 0] = ixz
        inertia[:, 1, 2] = inertia[:, 2, 1] = iyz
        # I_com = I_origin - m (|c|^2 I - c c^T)
        inertia -= m[:, None, None] * (np.einsum("ni,ni->n", c, c)[:, None, None] * self._eye
                                       - c[:, :, None] * c[:, None, :])
        return BodyModel(m, c, inertia, q, ok, R)
