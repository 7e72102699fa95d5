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
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from hybrid_drake.contact_probability import ContactProbabilityParams, contact_probability_scalar
from hybrid_drake.contact_velocity import wheel_aware_measurements, wheel_centre_measurements
from hybrid_drake.kinematics import LegGeometry

# estimated_state output layout (G frame): position, velocity, quaternion (w, x, y, z) of B in G,
# angular velocity of B in G expressed in G, contact points of FR, FL, HR, HL.
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
QUATERNION = slice(6, 10)
ANGULAR_VELOCITY = slice(10, 13)
CONTACT_POINTS = slice(13, 25)
ESTIMATE_SIZE = 25
# estimator_diagnostics output: rejected sample counts by cause, then their total.
REJECTION_CAUSES = ("non_finite", "stale_imu", "wheel_jump")


@dataclass
class EstimatorConfig:
    """Estimator parameters. Noise figures start from Cheetah-Software's PositionVelocityEstimator
    (reference/mini_cheetah.md) converted to explicit units: process noise is a random-walk
    density (variance per second, Q = value * dt), sensor noise a per-sample variance."""

    variant: Literal["wheel_aware", "baseline"] = "wheel_aware"
    rate_hz: float = 500.0  # Hz, filter rate (thesis: estimator at 500 Hz with the WBIC)
    kappa: float = 120.0  # -, noise gain for untrusted contacts, xi = I + kappa (I - P_c) (Eq. 4.15)
    gravity: float = 9.81  # m/s^2, as in the plant
    # Process noise (Eq. 4.21). Cheetah: 0.02 * dt/20 on p, 0.02 * 9.8 dt/20 on pdot, 0.002 dt on feet.
    process_noise_position: float = 1e-3  # m^2/s, omega_p
    process_noise_velocity: float = 9.8e-3  # (m/s)^2/s, omega_pdot
    # omega_p_w: the thesis leaves it open. p_w is the integral of pdot_w by construction, so tiny.
    process_noise_drive_position: float = 1e-6  # m^2/s
    # omega_pdot_w: open in the thesis. The IMU input (Eq. 4.20) drives pdot only, so pdot_w must
    # follow the wheels' accelerations through this random walk: ~ (2 m/s^2)^2 * 0.25 s.
    process_noise_drive_velocity: float = 1.0  # (m/s)^2/s
    process_noise_contact: float = 2e-3  # m^2/s, omega_p_cp (foot slip), scaled by xi
    # Sensor noise (R of Eq. 4.24), each scaled per leg by xi. Cheetah: 0.001, 0.1, 0.001.
    sensor_noise_contact_position: float = 1e-3  # m^2, p_cp^i
    sensor_noise_kinematic_velocity: float = 0.1  # (m/s)^2, pdot_cp_k^i (and the baseline's foot velocity)
    # pdot_cp_w^i: open in the thesis; the Hall PLL velocity is smooth, trusted like the legs' kinematics.
    sensor_noise_drive_velocity: float = 0.1  # (m/s)^2
    sensor_noise_contact_height: float = 1e-3  # m^2, baseline only: foot height = 0 (Cheetah)
    # Initial covariance: position known (G starts under the robot), velocities at rest.
    initial_position_variance: float = 1e-6  # m^2
    initial_velocity_variance: float = 1e-2  # (m/s)^2
    initial_contact_variance: float = 1e-4  # m^2
    # The sensors are sampled one tick before the filter reads them; the published estimate is
    # extrapolated over this lag (p + pdot * lag). Chosen: one period.
    output_lead_s: float = 0.002  # s
    # Wheel-encoder jump: a step larger than the speed limit allows plus this many Hall pulses.
    wheel_jump_margin_pulses: float = 2.0  # pulses
    contact: ContactProbabilityParams = field(default_factory=ContactProbabilityParams)  # Eq. 4.9

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not self.rate_hz > 0:
            out.append(("rate_hz", "must be > 0 Hz"))
        if self.kappa < 0:
            out.append(("kappa", "must be >= 0"))
        for name in ("process_noise_position", "process_noise_velocity", "process_noise_drive_position",
                     "process_noise_drive_velocity", "process_noise_contact", "sensor_noise_contact_position",
                     "sensor_noise_kinematic_velocity", "sensor_noise_drive_velocity",
                     "sensor_noise_contact_height", "initial_position_variance", "initial_velocity_variance",
                     "initial_contact_variance"):
            if not getattr(self, name) > 0:
                out.append((name, "must be > 0"))
        return out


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

    x: np.ndarray  # filter state (layout of the measurement model)
    P: np.ndarray  # its covariance (Eq. 4.13)
    quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))  # last good IMU
    w_B: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last good gyro, rad/s
    last_imu: np.ndarray | None = None  # raw last accepted IMU sample (10), for stale detection
    last_wheel: np.ndarray | None = None  # last finite wheel positions (4), for jump detection
    rejected: tuple[int, int, int] = (0, 0, 0)  # counts by REJECTION_CAUSES
    initialized: bool = False


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """R_WB from a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


class WheelAwareModel:
    """The thesis's filter: state Eq. 4.12, measurements Eq. 4.22."""

    variant = "wheel_aware"
    n_x, n_z = 24, 36
    pairs = ((0, 3), (6, 9))  # (position, velocity) blocks integrated by F (Eq. 4.19)
    contact_rows = slice(12, 24)

    def __init__(self, geom: LegGeometry, cfg: EstimatorConfig):
        self.geom = geom
        H = np.zeros((self.n_z, self.n_x))
        eye = np.eye(3)
        for i in range(4):
            r = 3 * i
            H[r:r + 3, 0:3] = -eye  # p_cp^i + p_w - p
            H[r:r + 3, 6:9] = eye
            H[r:r + 3, 12 + r:15 + r] = eye
            H[12 + r:15 + r, 3:6] = -eye  # pdot_w - pdot
            H[12 + r:15 + r, 9:12] = eye
            H[24 + r:27 + r, 9:12] = eye  # pdot_w
        self.H = H
        self.q_base = np.repeat([cfg.process_noise_position, cfg.process_noise_velocity,
                                 cfg.process_noise_drive_position, cfg.process_noise_drive_velocity]
                                + [cfg.process_noise_contact] * 4, 3)
        self.r_base = np.repeat([cfg.sensor_noise_contact_position, cfg.sensor_noise_kinematic_velocity,
                                 cfg.sensor_noise_drive_velocity], 12)
        self.r_leg = np.tile(np.repeat(np.arange(4), 3), 3)  # leg of each measurement row
        self.z = np.zeros(self.n_z)

    def measure(self, R, w_B, q, qd, wheel_rate) -> np.ndarray:
        p_rel, v_kin, v_drive = wheel_aware_measurements(self.geom, R, w_B, q, qd, wheel_rate)
        z = self.z
        z[0:12] = p_rel.ravel()
        z[12:24] = v_kin.ravel()
        z[24:36] = v_drive.ravel()
        return z

    def initial_state(self, z: np.ndarray) -> np.ndarray:
        x = np.zeros(self.n_x)
        p_rel = z[0:12].reshape(4, 3)
        x[2] = -p_rel[:, 2].mean()  # contact points on the ground, G's origin under the body
        x[12:24] = (x[0:3] + p_rel).ravel()
        return x

    def contact_points(self, x: np.ndarray) -> np.ndarray:
        return (x[12:24].reshape(4, 3) + x[6:9]).ravel()


class WheelCentreModel:
    """The open Mini Cheetah estimator on the wheeled robot: the wheel centre is the foot."""

    variant = "baseline"
    n_x, n_z = 18, 28
    pairs = ((0, 3),)
    contact_rows = slice(6, 18)

    def __init__(self, geom: LegGeometry, cfg: EstimatorConfig):
        self.geom = geom
        H = np.zeros((self.n_z, self.n_x))
        eye = np.eye(3)
        for i in range(4):
            r = 3 * i
            H[r:r + 3, 0:3] = -eye  # p_foot^i - p
            H[r:r + 3, 6 + r:9 + r] = eye
            H[12 + r:15 + r, 3:6] = -eye  # a still foot: its velocity relative to the body is -pdot
            H[24 + i, 8 + r] = 1.0  # foot height
        self.H = H
        self.q_base = np.repeat([cfg.process_noise_position, cfg.process_noise_velocity]
                                + [cfg.process_noise_contact] * 4, 3)
        self.r_base = np.concatenate([np.full(12, cfg.sensor_noise_contact_position),
                                      np.full(12, cfg.sensor_noise_kinematic_velocity),
                                      np.full(4, cfg.sensor_noise_contact_height)])
        self.r_leg = np.concatenate([np.repeat(np.arange(4), 3), np.repeat(np.arange(4), 3), np.arange(4)])
        self.z = np.zeros(self.n_z)

    def measure(self, R, w_B, q, qd, wheel_rate) -> np.ndarray:
        p_rel, v_rel = wheel_centre_measurements(self.geom, R, w_B, q, qd)
        z = self.z
        z[0:12] = p_rel.ravel()
        z[12:24] = v_rel.ravel()
        z[24:28] = 0.0
        return z

    def initial_state(self, z: np.ndarray) -> np.ndarray:
        x = np.zeros(self.n_x)
        p_rel = z[0:12].reshape(4, 3)
        x[2] = -p_rel[:, 2].mean()
        x[6:18] = (x[0:3] + p_rel).ravel()
        return x

    def contact_points(self, x: np.ndarray) -> np.ndarray:
        return x[6:18].copy()


MODELS = {"wheel_aware": WheelAwareModel, "baseline": WheelCentreModel}


class KalmanEstimator:
    """The KF of 4.3.3 around one measurement model; `step(state, sample) -> state`."""

    def __init__(self, geom: LegGeometry, config: EstimatorConfig, wheel_speed_limit: float,
                 pulses_per_rev: int):
        self.config = config
        self.model = MODELS[config.variant](geom, config)
        self.dt = 1.0 / config.rate_hz
        m, dt = self.model, self.dt
        self.F = np.eye(m.n_x)  # Eq. 4.19
        for i, j in m.pairs:
            self.F[i:i + 3, j:j + 3] = dt * np.eye(3)
        self.B = np.zeros((m.n_x, 3))  # Eq. 4.20
        self.B[3:6] = dt * np.eye(3)
        self.H, self.HT = m.H, m.H.T.copy()
        self.q_dt = m.q_base * dt
        self.diag_x = np.diag_indices(m.n_x)
        self.diag_z = np.diag_indices(m.n_z)
        self.max_wheel_step = wheel_speed_limit * dt + config.wheel_jump_margin_pulses * 2 * math.pi / pulses_per_rev
        self.max_wheel_speed = 1.5 * wheel_speed_limit
        self.g = np.array([0.0, 0.0, -config.gravity])

    def initial_state(self) -> FilterState:
        m = self.model
        return FilterState(np.zeros(m.n_x), np.eye(m.n_x))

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
        x = self.F @ x + self.B @ u
        P = self.F @ P @ self.F.T
        q = self.q_dt.copy()
        q[self.model.contact_rows] *= np.repeat(xi, 3)
        P[self.diag_x] += q
        return x, P

    # -- Eq. 4.23-4.27 ------------------------------------------------------------------
    def correct(self, x: np.ndarray, P: np.ndarray, z: np.ndarray, xi: np.ndarray):
        HP = self.H @ P
        S = HP @ self.HT
        S[self.diag_z] += self.model.r_base * xi[self.model.r_leg]
        KT = np.linalg.solve(S, HP)  # K^T = S^-1 H P (S and P symmetric)
        x = x + KT.T @ (z - self.H @ x)
        P = P - HP.T @ KT
        return x, 0.5 * (P + P.T)

    def step(self, state: FilterState, s: SensorSample) -> FilterState:
        """One filter tick: validate the sample, predict with the IMU, correct with the legs and wheels."""
        bad = [0, 0, 0]
        imu = np.concatenate([s.imu_orientation, s.imu_angular_velocity, s.imu_linear_acceleration])
        imu_ok = bool(np.isfinite(imu).all()) and abs(float(imu[:4] @ imu[:4]) - 1.0) < 0.02
        if not imu_ok:
            bad[0] += 1
        elif state.last_imu is not None and np.array_equal(imu, state.last_imu):
            bad[1] += 1
            imu_ok = False
        q, qd = s.leg_joint_position, s.leg_joint_velocity
        legs_ok = bool(np.isfinite(q).all() and np.isfinite(qd).all())
        wheels_ok = bool(np.isfinite(s.wheel_position).all() and np.isfinite(s.wheel_velocity).all())
        if not (legs_ok and wheels_ok):
            bad[0] += 1
        last_wheel = state.last_wheel
        if wheels_ok:
            jump = bool(np.abs(s.wheel_velocity).max() > self.max_wheel_speed) or (
                last_wheel is not None and bool(np.abs(s.wheel_position - last_wheel).max() > self.max_wheel_step))
            if jump:
                bad[2] += 1
                wheels_ok = False
            last_wheel = s.wheel_position.copy()
        quat = imu[:4] / math.sqrt(float(imu[:4] @ imu[:4])) if imu_ok else state.quaternion
        w_B = imu[4:7] if imu_ok else state.w_B
        rejected = tuple(a + b for a, b in zip(state.rejected, bad, strict=True))
        common = dict(quaternion=quat, w_B=w_B, last_imu=imu if imu_ok else state.last_imu,
                      last_wheel=last_wheel, rejected=rejected)
        R = quaternion_to_rotation(quat)
        measured = legs_ok and wheels_ok
        if not state.initialized:
            if not (imu_ok and measured):
                return replace(state, **common)
            z = self.model.measure(R, w_B, q.reshape(4, 3), qd.reshape(4, 3), s.wheel_velocity)
            P0 = np.diag(np.repeat(self._initial_variances(), 3))
            return FilterState(self.model.initial_state(z), P0, initialized=True, **common)
        xi = self.noise_gain(s.contact_schedule)
        u = R @ imu[7:10] + self.g if imu_ok else np.zeros(3)  # Eq. 4.16
        x, P = self.predict(state.x, state.P, u, xi)
        if measured:
            z = self.model.measure(R, w_B, q.reshape(4, 3), qd.reshape(4, 3), s.wheel_velocity)
            x, P = self.correct(x, P, z, xi)
        if not (np.isfinite(x).all() and np.isfinite(P).all()):  # never publish a poisoned state
            common["rejected"] = (rejected[0] + 1, rejected[1], rejected[2])
            return replace(state, **common)
        return FilterState(x, P, initialized=True, **common)

    def _initial_variances(self) -> np.ndarray:
        c = self.config
        per_block = {"wheel_aware": [c.initial_position_variance, c.initial_velocity_variance,
                                     c.initial_position_variance, c.initial_velocity_variance],
                     "baseline": [c.initial_position_variance, c.initial_velocity_variance]}[self.model.variant]
        return np.array(per_block + [c.initial_contact_variance] * 4)

    def estimate(self, state: FilterState) -> np.ndarray:
        """The estimated_state vector (ESTIMATE_SIZE) in the layout of the module constants."""
        out = np.zeros(ESTIMATE_SIZE)
        out[QUATERNION] = state.quaternion
        if not state.initialized:
            return out
        x = state.x
        out[POSITION] = x[0:3] + x[3:6] * self.config.output_lead_s
        out[VELOCITY] = x[3:6]
        out[ANGULAR_VELOCITY] = quaternion_to_rotation(state.quaternion) @ state.w_B
        out[CONTACT_POINTS] = self.model.contact_points(x)
        return out

    def diagnostics(self, state: FilterState) -> np.ndarray:
        """Rejected sample counts by REJECTION_CAUSES, then their total."""
        return np.array(list(state.rejected) + [sum(state.rejected)], dtype=float)
