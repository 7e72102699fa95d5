"""The state estimator's Kalman filter (thesis 4.3.3), pure numpy, two measurement models.

One linear KF (prediction Eq. 4.16-4.21, correction Eq. 4.23-4.27) whose state layout,
measurement vector and noise live in a small measurement-model object:

* `WheelAwareModel` (the thesis): state x = (p, pdot, p_w, pdot_w, p_cp^1..4) (Eq. 4.12),
  measurements z = (p_cp^i, pdot_cp_k^i, pdot_cp_w^i) (Eq. 4.22). The contact points of the
  state are the leg-fixed points of Eq. 4.4 in G, minus the driving displacement p_w, so they
  stay put while the wheels roll (F of Eq. 4.19 keeps them constant):
  ``p + R p_cp_B = p_cp^i + p_w``, ``v_kin = pdot_w - pdot``, ``v_drive = pdot_w``.
* `WheelCentreModel` (the open Mini Cheetah estimator, the baseline): x = (p, pdot, p_foot^1..4),
  z = (p_foot - p, foot velocity relative to the body, foot height), the foot being the wheel
  centre, assumed still on the ground at height 0; no wheel rotation, no driving terms.

The filter state is a plain value object (`FilterState`) passed in and returned, so the
LeafSystem keeps it in the Context. Bad samples (non-finite values, a repeated IMU sample, a
wheel-encoder jump) are rejected and counted; the filter then predicts without them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hybrid_drake.config.estimator_config import EstimatorConfig
from hybrid_drake.estimation.contact_probability import contact_probability_scalar
from hybrid_drake.model.contact_velocity import wheel_aware_matrix, wheel_centre_matrix
from hybrid_drake.model.estimated_state import (
    ANGULAR_VELOCITY_B,
    ANGULAR_VELOCITY_G,
    CONTACT_POINTS,
    ESTIMATE_SIZE,
    POSITION,
    QUATERNION,
    RPY,
    VELOCITY,
    rpy_from_rotation,
)
from hybrid_drake.model.kinematics import LegConstants, LegGeometry
from hybrid_drake.model.rotations import quaternion_to_rotation

# estimator_diagnostics output: rejected sample counts by cause, then their total.
REJECTION_CAUSES = ("non_finite", "stale_imu", "wheel_jump")


@dataclass(frozen=True)
class SensorSample:
    """One tick of sensor data, as on the robot interface (robot_interface.py)."""

    imu_orientation: np.ndarray  # (4,) w, x, y, z of B in G
    imu_angular_velocity: np.ndarray  # (3,) rad/s in B
    imu_linear_acceleration: np.ndarray  # (3,) m/s^2 specific force in B
    leg_joint_position: np.ndarray  # (12,) rad
    leg_joint_velocity: np.ndarray  # (12,) rad/s
    wheel_position: np.ndarray  # (4,) rad
    wheel_velocity: np.ndarray  # (4,) rad/s
    # (8,) planned contact s_phi (4) then phase in the sub-phase (4); phase < 0: P = s_phi.
    contact_schedule: np.ndarray = field(default_factory=lambda: np.array([1.0] * 4 + [-1.0] * 4))


@dataclass(frozen=True)
class FilterState:
    """Everything the filter remembers between ticks."""

    x: np.ndarray  # (n, 3) filter state, rows of the measurement model, one column per axis of G
    P: np.ndarray  # (3, n, n) its covariance per axis (Eq. 4.13)
    quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))  # last good IMU
    gyro: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last good gyro (w_B), rad/s
    last_imu: np.ndarray | None = None  # raw last accepted IMU sample (10), for stale detection
    last_wheel: np.ndarray | None = None  # last finite wheel positions (4), for jump detection
    rejected: tuple[int, int, int] = (0, 0, 0)  # counts by REJECTION_CAUSES
    initialized: bool = False
    # Steady-state gain: K^T of the last correction, and the noise gains xi it is valid for once
    # it has stopped changing (then P and K are held while xi stays the same).
    gain: np.ndarray | None = None
    gain_xi: np.ndarray | None = None

    def __deepcopy__(self, memo) -> FilterState:
        """A value: the filter never writes into a FilterState's arrays, it makes new ones. So a
        Context clone (which deep-copies abstract state every update) may share them."""
        return self


def _stack(H1: np.ndarray) -> np.ndarray:
    return np.repeat(H1[None], 3, axis=0)


class WheelAwareModel:
    """The thesis's filter: state Eq. 4.12, measurements Eq. 4.22 (per-axis rows, see KalmanEstimator)."""

    variant = "wheel_aware"
    rows = ("p", "pdot", "p_w", "pdot_w", "p_cp1", "p_cp2", "p_cp3", "p_cp4")  # x rows, one column per axis
    n, m = 8, 12  # per axis: states, measurements (p_rel x4, v_kin x4, v_drive x4)
    pairs = ((0, 1), (2, 3))  # (position, velocity) rows integrated by F (Eq. 4.19)
    contact_rows = slice(4, 8)

    def __init__(self, geom: LegGeometry, cfg: EstimatorConfig):
        self.legs = LegConstants(geom)
        H = np.zeros((self.m, self.n))
        for i in range(4):
            H[i, [0, 2, 4 + i]] = (-1.0, 1.0, 1.0)  # p_cp^i + p_w - p
            H[4 + i, [1, 3]] = (-1.0, 1.0)  # pdot_w - pdot
            H[8 + i, 3] = 1.0  # pdot_w
        self.H = _stack(H)
        self.q_base = np.array([cfg.process_noise_position, cfg.process_noise_velocity,
                                cfg.process_noise_drive_position, cfg.process_noise_drive_velocity]
                               + [cfg.process_noise_contact] * 4)
        self.r_base = np.repeat([cfg.sensor_noise_contact_position, cfg.sensor_noise_kinematic_velocity,
                                 cfg.sensor_noise_drive_velocity], 4)
        self.r_leg = np.tile(np.arange(4), 3)  # leg of each measurement row
        self.p0 = np.array([cfg.initial_position_variance, cfg.initial_velocity_variance,
                            cfg.initial_position_variance, cfg.initial_velocity_variance]
                           + [cfg.initial_contact_variance] * 4)

    def measure(self, R, w_B, q, qd, wheel_rate) -> np.ndarray:
        """Z (m, 3): one measurement column per axis of G."""
        return wheel_aware_matrix(self.legs, R, w_B, q, qd, wheel_rate).T

    def initial_state(self, Z: np.ndarray) -> np.ndarray:
        x = np.zeros((self.n, 3))
        x[0, 2] = -Z[0:4, 2].mean()  # contact points on the ground, G's origin under the body
        x[4:8] = x[0] + Z[0:4]
        return x

    def contact_points(self, x: np.ndarray) -> np.ndarray:
        return (x[4:8] + x[2]).ravel()


class WheelCentreModel:
    """The open Mini Cheetah estimator on the wheeled robot: the wheel centre is the foot."""

    variant = "baseline"
    rows = ("p", "pdot", "p_foot1", "p_foot2", "p_foot3", "p_foot4")
    n, m = 6, 12  # per axis; measurements p_rel x4, v_rel x4, foot height x4 (z axis only)
    pairs = ((0, 1),)
    contact_rows = slice(2, 6)

    def __init__(self, geom: LegGeometry, cfg: EstimatorConfig):
        self.legs = LegConstants(geom)
        H = np.zeros((self.m, self.n))
        for i in range(4):
            H[i, [0, 2 + i]] = (-1.0, 1.0)  # p_foot^i - p
            H[4 + i, 1] = -1.0  # a still foot: its velocity relative to the body is -pdot
        self.H = _stack(H)
        for i in range(4):
            self.H[2, 8 + i, 2 + i] = 1.0  # foot height, z only (rows of x and y carry nothing)
        self.q_base = np.array([cfg.process_noise_position, cfg.process_noise_velocity]
                               + [cfg.process_noise_contact] * 4)
        self.r_base = np.repeat([cfg.sensor_noise_contact_position, cfg.sensor_noise_kinematic_velocity,
                                 cfg.sensor_noise_contact_height], 4)
        self.r_leg = np.tile(np.arange(4), 3)
        self.p0 = np.array([cfg.initial_position_variance, cfg.initial_velocity_variance]
                           + [cfg.initial_contact_variance] * 4)
        self.z = np.zeros((self.m, 3))

    def measure(self, R, w_B, q, qd, wheel_rate) -> np.ndarray:
        Z = self.z.copy()
        Z[0:8] = wheel_centre_matrix(self.legs, R, w_B, q, qd).T  # rows 8:12 stay 0: feet on the ground
        return Z

    def initial_state(self, Z: np.ndarray) -> np.ndarray:
        x = np.zeros((self.n, 3))
        x[0, 2] = -Z[0:4, 2].mean()
        x[2:6] = x[0] + Z[0:4]
        return x

    def contact_points(self, x: np.ndarray) -> np.ndarray:
        return x[2:6].ravel()


MODELS = {"wheel_aware": WheelAwareModel, "baseline": WheelCentreModel}


class KalmanEstimator:
    """The KF of 4.3.3 around one measurement model; `step(state, sample) -> state`.

    Every block of F, B, H, Q and R in Eq. 4.19-4.24 is a multiple of I3 (the baseline's foot
    height aside, which only the z axis measures), so the filter splits exactly into three
    per-axis filters that share their structure: x is kept as (n, 3) -- x.ravel() is the
    state vector of Eq. 4.12 -- and P as (3, n, n), the per-axis blocks of Eq. 4.13 (the full
    covariance has no cross-axis terms). Same equations, 27 times fewer flops.
    """

    def __init__(self, geom: LegGeometry, config: EstimatorConfig, wheel_speed_limit: float,
                 pulses_per_rev: int, rate_hz: float = 500.0):
        self.config = config
        self.model = MODELS[config.variant](geom, config)
        self.dt = 1.0 / rate_hz
        m, dt = self.model, self.dt
        self.F = np.eye(m.n)  # Eq. 4.19, per axis
        for i, j in m.pairs:
            self.F[i, j] = dt
        self.FT = self.F.T.copy()
        self.B = np.zeros((m.n, 1))  # Eq. 4.20, per axis
        self.B[1] = dt
        self.H = m.H  # (3, m, n)
        self.HT = np.ascontiguousarray(m.H.transpose(0, 2, 1))
        self.q_dt = m.q_base * dt
        self.ix = np.arange(m.n)
        self.iz = np.arange(m.m)
        self.max_wheel_step = wheel_speed_limit * dt + config.wheel_jump_margin_pulses * 2 * math.pi / pulses_per_rev
        self.max_wheel_speed = 1.5 * wheel_speed_limit
        self.g = np.array([0.0, 0.0, -config.gravity])

    def initial_state(self) -> FilterState:
        m = self.model
        return FilterState(np.zeros((m.n, 3)), np.repeat(np.eye(m.n)[None], 3, axis=0))

    # -- Eq. 4.9, 4.14, 4.15 ------------------------------------------------------------
    def noise_gain(self, schedule: np.ndarray) -> np.ndarray:
        """xi per leg (4,): 1 + kappa (1 - P(c | s_phi, phi)) (Eq. 4.15, the diagonal of Eq. 4.14)."""
        xi = np.empty(4)
        for i in range(4):
            s, phase = float(schedule[i]), float(schedule[4 + i])
            if not (math.isfinite(s) and math.isfinite(phase)):
                p = 1.0
            elif phase < 0.0:
                p = min(1.0, max(0.0, s))
            else:
                p = contact_probability_scalar(s, phase, self.config.contact)
            xi[i] = 1.0 + self.config.kappa * (1.0 - p)
        return xi

    # -- Eq. 4.16-4.18 ------------------------------------------------------------------
    def predict(self, x: np.ndarray, P: np.ndarray, u: np.ndarray, xi: np.ndarray):
        x = self.F @ x + self.B * u
        P = self.F @ P @ self.FT
        q = self.q_dt.copy()
        q[self.model.contact_rows] *= xi  # Eq. 4.21: omega_p_cp xi
        P[:, self.ix, self.ix] += q
        return x, P

    # -- Eq. 4.23-4.27 ------------------------------------------------------------------
    def correct(self, x: np.ndarray, P: np.ndarray, Z: np.ndarray, xi: np.ndarray):
        HP = self.H @ P  # (3, m, n)
        S = HP @ self.HT  # Eq. 4.24
        S[:, self.iz, self.iz] += self.model.r_base * xi[self.model.r_leg]
        KT = np.linalg.solve(S, HP)  # K^T = S^-1 H P (Eq. 4.25; S and P symmetric)
        innovation = Z.T[:, :, None] - self.H @ x.T[:, :, None]  # Eq. 4.23, (3, m, 1)
        x = x + (KT.transpose(0, 2, 1) @ innovation)[:, :, 0].T  # Eq. 4.26
        P = P - HP.transpose(0, 2, 1) @ KT  # Eq. 4.27
        return x, 0.5 * (P + P.transpose(0, 2, 1)), KT

    def step(self, state: FilterState, s: SensorSample) -> FilterState:
        """One filter tick: validate the sample, predict with the IMU, correct with the legs and wheels.

        Rejected (and counted): a non-finite or non-unit IMU sample, or non-finite encoders
        (`non_finite`); an IMU sample bit-identical to the last accepted one (`stale_imu`); a
        wheel angle step beyond the speed limit, or a wheel speed beyond 1.5 times it
        (`wheel_jump`). Without the IMU the filter predicts at constant velocity with the last
        good orientation; without the encoders it skips the correction.
        """
        n_bad, n_stale, n_jump = state.rejected
        imu = np.concatenate((s.imu_orientation, s.imu_angular_velocity, s.imu_linear_acceleration))
        norm2 = float(imu[0:4] @ imu[0:4])
        imu_ok = abs(norm2 - 1.0) < 0.02 and bool(np.isfinite(imu).all())
        if not imu_ok:
            n_bad += 1
        elif state.last_imu is not None and np.array_equal(imu, state.last_imu):
            n_stale += 1
            imu_ok = False
        q, qd, wheel_rate = s.leg_joint_position, s.leg_joint_velocity, s.wheel_velocity
        enc = np.concatenate((q, qd, s.wheel_position, wheel_rate))
        measured = bool(np.isfinite(enc).all())
        last_wheel = state.last_wheel
        if not measured:
            n_bad += 1
        else:
            step = float(np.abs(s.wheel_position - last_wheel).max()) if last_wheel is not None else 0.0
            if step > self.max_wheel_step or float(np.abs(wheel_rate).max()) > self.max_wheel_speed:
                n_jump += 1
                measured = False
            last_wheel = enc[24:28]
        if imu_ok:
            quat, w_B, last_imu = imu[0:4] / math.sqrt(norm2), imu[4:7], imu
        else:
            quat, w_B, last_imu = state.quaternion, state.gyro, state.last_imu
        R = quaternion_to_rotation(quat)
        keep = (quat, w_B, last_imu, last_wheel, (n_bad, n_stale, n_jump))
        if not state.initialized:
            if not (imu_ok and measured):
                return FilterState(state.x, state.P, *keep)
            x0 = self.model.initial_state(self.model.measure(R, w_B, q, qd, wheel_rate))
            return FilterState(x0, np.repeat(np.diag(self.model.p0)[None], 3, axis=0), *keep, initialized=True)
        xi = self.noise_gain(s.contact_schedule)
        u = R @ imu[7:10] + self.g if imu_ok else np.zeros(3)  # Eq. 4.16
        gain = state.gain if measured and state.gain_xi is not None and np.array_equal(xi, state.gain_xi) else None
        if gain is not None:  # steady state: P and K settled for these noise gains
            x = self.F @ state.x + self.B * u
            Z = self.model.measure(R, w_B, q, qd, wheel_rate)
            x = x + (gain.transpose(0, 2, 1) @ (Z.T[:, :, None] - self.H @ x.T[:, :, None]))[:, :, 0].T
            P, gain_xi = state.P, state.gain_xi
        else:
            x, P = self.predict(state.x, state.P, u, xi)
            gain_xi = None
            if measured:
                x, P, gain = self.correct(x, P, self.model.measure(R, w_B, q, qd, wheel_rate), xi)
                settled = state.gain is not None and np.abs(gain - state.gain).max() < 1e-9 * np.abs(gain).max()
                gain_xi = xi if settled else None
        if not (np.isfinite(x).all() and np.isfinite(P).all()):  # never publish a poisoned state
            return FilterState(state.x, state.P, *keep[:4], (n_bad + 1, n_stale, n_jump), initialized=True)
        return FilterState(x, P, *keep, initialized=True, gain=gain, gain_xi=gain_xi)

    def estimate(self, state: FilterState) -> np.ndarray:
        """The estimated_state vector in the layout of model/estimated_state.py."""
        out = np.zeros(ESTIMATE_SIZE)
        out[QUATERNION] = state.quaternion
        R = quaternion_to_rotation(state.quaternion)
        out[RPY] = rpy_from_rotation(R)
        if not state.initialized:
            return out
        x = state.x
        out[POSITION] = x[0] + x[1] * self.config.output_lead_s
        out[VELOCITY] = x[1]
        out[ANGULAR_VELOCITY_G] = R @ state.gyro
        out[ANGULAR_VELOCITY_B] = state.gyro
        out[CONTACT_POINTS] = self.model.contact_points(x)
        return out

    def diagnostics(self, state: FilterState) -> np.ndarray:
        """Rejected sample counts by REJECTION_CAUSES, then their total."""
        return np.array(list(state.rejected) + [sum(state.rejected)], dtype=float)
