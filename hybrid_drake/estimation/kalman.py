"""The state estimator's Kalman filter (thesis 4.3.3), two measurement models.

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

The filter state is one float64 vector (`FilterState` wraps it read-only, passed in and returned;
the LeafSystem keeps the vector as discrete state). Bad samples (non-finite values, a repeated IMU
sample, a wheel-encoder jump) are rejected and counted; the filter then predicts without them.
The tick's math is kernels (kalman_kernels.py); this module packs their constants once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hybrid_drake.config.estimator_config import EstimatorConfig
from hybrid_drake.estimation import kalman_kernels as kk
from hybrid_drake.estimation.contact_probability import pack_params
from hybrid_drake.estimation.kalman_kernels import DIAGNOSTICS_SIZE, REJECTION_CAUSES  # noqa: F401 (re-export)
from hybrid_drake.model.estimated_state import ESTIMATE_SIZE
from hybrid_drake.model.jit import warm_up
from hybrid_drake.model.kinematics import LegConstants, LegGeometry

# No schedule known: every leg in contact, no phase (P(c) = s_phi = 1).
DEFAULT_SCHEDULE = np.array([1.0] * kk.N_LEGS + [-1.0] * kk.N_LEGS)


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
    contact_schedule: np.ndarray = field(default_factory=lambda: DEFAULT_SCHEDULE.copy())


class FilterState:
    """Everything the filter remembers between ticks: one read-only float64 vector `vec` in the layout
    of `kalman_kernels.state_offsets(n, m)` (n states, m measurements per axis), with named views.

    A value: the filter never writes into a FilterState, it makes a new one (so a Context clone
    may share it)."""

    __slots__ = ("vec", "n", "m", "_p", "_quat", "_gyro", "_gain", "_gain_xi", "_meta0")

    def __init__(self, vec: np.ndarray, n: int, m: int):
        vec.flags.writeable = False
        self.vec, self.n, self.m = vec, n, m
        _, self._p, self._quat, self._gyro, _, _, self._gain, self._gain_xi, self._meta0, _ = kk.state_offsets(n, m)

    def __deepcopy__(self, memo) -> FilterState:
        return self

    def _meta(self, k: int) -> float:
        return float(self.vec[self._meta0 + k])

    @property
    def x(self) -> np.ndarray:
        """(n, 3) filter state, rows of the measurement model, one column per axis of G."""
        return self.vec[0:3 * self.n].reshape(self.n, 3)

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (the thesis's name)
        """(3, n, n) its covariance per axis (Eq. 4.13)."""
        return self.vec[self._p:self._quat].reshape(3, self.n, self.n)

    @property
    def quaternion(self) -> np.ndarray:
        """(4,) the last good IMU orientation (w, x, y, z), normalised."""
        return self.vec[self._quat:self._gyro]

    @property
    def gyro(self) -> np.ndarray:
        """(3,) the last good gyro (w_B), rad/s."""
        return self.vec[self._gyro:self._gyro + 3]

    @property
    def gain(self) -> np.ndarray | None:
        """(3, m, n) K^T of the last correction, None when the last tick did not correct."""
        return self.vec[self._gain:self._gain_xi].reshape(3, self.m, self.n) if self._meta(kk.M_HAS_GAIN) else None

    @property
    def gain_xi(self) -> np.ndarray | None:
        """(4,) the noise gains xi the held gain is steady for (P and K held while xi stays), or None."""
        return self.vec[self._gain_xi:self._meta0] if self._meta(kk.M_HAS_GAIN_XI) else None

    @property
    def rejected(self) -> tuple[int, int, int]:
        """Rejected sample counts by REJECTION_CAUSES."""
        return tuple(int(self._meta(k)) for k in (kk.M_BAD, kk.M_STALE, kk.M_JUMP))

    @property
    def initialized(self) -> bool:
        return bool(self._meta(kk.M_INITIALIZED))


def _stack(H1: np.ndarray) -> np.ndarray:
    return np.repeat(H1[None], 3, axis=0)


def _f64(a) -> np.ndarray:
    """a as a writable float64 C-contiguous 1-D array (the kernels' one signature)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 1 and a.flags.c_contiguous \
            and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64).reshape(-1)


def _measure(code: int, legs: LegConstants, R, w_B, q, qd, wheel_rate) -> np.ndarray:
    Z = kk.measure_columns(code, legs.packed, np.ascontiguousarray(R, dtype=np.float64), _f64(w_B), _f64(q),
                           _f64(qd), _f64(wheel_rate))
    return Z.T.copy()


class WheelAwareModel:
    """The thesis's filter: state Eq. 4.12, measurements Eq. 4.22 (per-axis rows, see KalmanEstimator)."""

    variant, code = "wheel_aware", kk.WHEEL_AWARE
    rows = ("p", "pdot", "p_w", "pdot_w", "p_cp1", "p_cp2", "p_cp3", "p_cp4")  # x rows, one column per axis
    P, PDOT, PW, PDOTW, CP = range(5)  # rows of x; the contact points from CP on
    n, m = 8, 12  # per axis: states, measurements (p_rel x4, v_kin x4, v_drive x4)
    pairs = ((P, PDOT), (PW, PDOTW))  # (position, velocity) rows integrated by F (Eq. 4.19)
    contact_rows = slice(CP, CP + kk.N_LEGS)

    def __init__(self, geom: LegGeometry, cfg: EstimatorConfig):
        self.legs = LegConstants(geom)
        H = np.zeros((self.m, self.n))
        for i in range(kk.N_LEGS):
            H[kk.Z_REL + i, [self.P, self.PW, self.CP + i]] = (-1.0, 1.0, 1.0)  # p_cp^i + p_w - p
            H[kk.Z_VEL + i, [self.PDOT, self.PDOTW]] = (-1.0, 1.0)  # pdot_w - pdot
            H[kk.Z_DRIVE + i, self.PDOTW] = 1.0  # pdot_w
        self.H = _stack(H)
        self.q_base = np.array([cfg.process_noise_position, cfg.process_noise_velocity,
                                cfg.process_noise_drive_position, cfg.process_noise_drive_velocity]
                               + [cfg.process_noise_contact] * 4)
        self.r_base = np.repeat([cfg.sensor_noise_contact_position, cfg.sensor_noise_kinematic_velocity,
                                 cfg.sensor_noise_drive_velocity], kk.N_LEGS)
        self.r_leg = np.tile(np.arange(kk.N_LEGS), 3)  # leg of each measurement row
        self.p0 = np.array([cfg.initial_position_variance, cfg.initial_velocity_variance,
                            cfg.initial_position_variance, cfg.initial_velocity_variance]
                           + [cfg.initial_contact_variance] * 4)

    def measure(self, R, w_B, q, qd, wheel_rate) -> np.ndarray:
        """Z (m, 3): one measurement column per axis of G."""
        return _measure(self.code, self.legs, R, w_B, q, qd, wheel_rate)


class WheelCentreModel:
    """The open Mini Cheetah estimator on the wheeled robot: the wheel centre is the foot."""

    variant, code = "baseline", kk.BASELINE
    rows = ("p", "pdot", "p_foot1", "p_foot2", "p_foot3", "p_foot4")
    P, PDOT, CP = range(3)  # rows of x; the feet from CP on
    n, m = 6, 12  # per axis; measurements p_rel x4, v_rel x4, foot height x4 (z axis only)
    pairs = ((P, PDOT),)
    contact_rows = slice(CP, CP + kk.N_LEGS)

    def __init__(self, geom: LegGeometry, cfg: EstimatorConfig):
        self.legs = LegConstants(geom)
        H = np.zeros((self.m, self.n))
        for i in range(kk.N_LEGS):
            H[kk.Z_REL + i, [self.P, self.CP + i]] = (-1.0, 1.0)  # p_foot^i - p
            H[kk.Z_VEL + i, self.PDOT] = -1.0  # a still foot: its velocity relative to the body is -pdot
        self.H = _stack(H)
        for i in range(kk.N_LEGS):  # foot height, z only (rows of x and y carry nothing)
            self.H[2, kk.Z_DRIVE + i, self.CP + i] = 1.0
        self.q_base = np.array([cfg.process_noise_position, cfg.process_noise_velocity]
                               + [cfg.process_noise_contact] * 4)
        self.r_base = np.repeat([cfg.sensor_noise_contact_position, cfg.sensor_noise_kinematic_velocity,
                                 cfg.sensor_noise_contact_height], kk.N_LEGS)
        self.r_leg = np.tile(np.arange(kk.N_LEGS), 3)
        self.p0 = np.array([cfg.initial_position_variance, cfg.initial_velocity_variance]
                           + [cfg.initial_contact_variance] * 4)

    def measure(self, R, w_B, q, qd, wheel_rate) -> np.ndarray:
        """Z (m, 3); rows 8:12 are 0: the feet on the ground."""
        return _measure(self.code, self.legs, R, w_B, q, qd, wheel_rate)



MODELS = {"wheel_aware": WheelAwareModel, "baseline": WheelCentreModel}


class KalmanEstimator:
    """The KF of 4.3.3 around one measurement model; `step(state, sample) -> state`.

    Every block of F, B, H, Q and R in Eq. 4.19-4.24 is a multiple of I3 (the baseline's foot
    height aside, which only the z axis measures), so the filter splits exactly into three
    per-axis filters that share their structure: x is kept as (n, 3) -- x.ravel() is the
    state vector of Eq. 4.12 -- and P as (3, n, n), the per-axis blocks of Eq. 4.13 (the full
    covariance has no cross-axis terms). Same equations, 27 times fewer flops. The tick is
    `kalman_kernels.filter_step` on the constants packed here once (`_kernel_args`).
    """

    def __init__(self, geom: LegGeometry, config: EstimatorConfig, wheel_speed_limit: float,
                 pulses_per_rev: int, rate_hz: float = 500.0):
        self.config = config
        self.model = MODELS[config.variant](geom, config)
        self.dt = 1.0 / rate_hz
        m, dt = self.model, self.dt
        # The kernels' layout: p, pdot (and p_w) first, the contact rows last, measurement row j is leg j % 4.
        assert (m.P, m.PDOT, getattr(m, "PW", kk.X_PW)) == (kk.X_P, kk.X_PDOT, kk.X_PW)
        assert m.contact_rows == slice(m.n - kk.N_LEGS, m.n) and (m.r_leg == np.arange(m.m) % kk.N_LEGS).all()
        self.F = np.eye(m.n)  # Eq. 4.19, per axis
        for i, j in m.pairs:
            self.F[i, j] = dt
        self.H = m.H  # (3, m, n)
        self.q_dt = m.q_base * dt
        self.max_wheel_step = wheel_speed_limit * dt + config.wheel_jump_margin_pulses * 2 * math.pi / pulses_per_rev
        self.max_wheel_speed = 1.5 * wheel_speed_limit
        cfg = np.zeros(kk.CFG_SIZE)
        cfg[[kk.C_VARIANT, kk.C_N, kk.C_M, kk.C_DT]] = m.code, m.n, m.m, dt
        cfg[[kk.C_MAX_STEP, kk.C_MAX_SPEED, kk.C_GRAVITY, kk.C_KAPPA, kk.C_LEAD]] = (
            self.max_wheel_step, self.max_wheel_speed, config.gravity, config.kappa, config.output_lead_s)
        cfg[kk.C_CONTACT:] = pack_params(config.contact)
        self.cfg = cfg
        self.size = kk.state_offsets(m.n, m.m)[-1]
        self._kernel_args = (cfg, self.F, np.ascontiguousarray(self.H), self.q_dt, m.r_base.astype(float),
                             m.p0.astype(float), m.legs.packed)
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile (or load) the tick's kernels for the argument types of the loop: a read-only prior
        (as a Context's state and a FilterState give it), writable sensor arrays and outputs."""
        prior = self.initial_state().vec
        post, est, diag = np.empty(self.size), np.empty(ESTIMATE_SIZE), np.empty(DIAGNOSTICS_SIZE)
        sensors = (np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3), np.zeros(12), np.zeros(12), np.zeros(4),
                   np.zeros(4), DEFAULT_SCHEDULE.copy())
        warm_up((kk.filter_step, (*self._kernel_args, prior, *sensors, post)),
                (kk.filter_outputs, (self.cfg, prior, est, diag)))

    def step_into(self, prior: np.ndarray, imu_q, imu_w, imu_a, q, qd, wheel_pos, wheel_vel, schedule,
                  post: np.ndarray) -> None:
        """One tick from the state vector `prior` into `post` (float64 1-D arrays; see `step`)."""
        kk.filter_step(*self._kernel_args, prior, imu_q, imu_w, imu_a, q, qd, wheel_pos, wheel_vel, schedule, post)

    def outputs_into(self, state: np.ndarray, estimate: np.ndarray, diagnostics: np.ndarray) -> None:
        """`estimate` and `diagnostics` of the state vector, written in place."""
        kk.filter_outputs(self.cfg, state, estimate, diagnostics)

    def initial_state(self) -> FilterState:
        m = self.model
        vec = np.zeros(self.size)
        _, p, quat, *_ = kk.state_offsets(m.n, m.m)
        vec[p:quat] = np.repeat(np.eye(m.n)[None], 3, axis=0).ravel()
        vec[quat] = 1.0  # identity orientation (w first)
        return FilterState(vec, m.n, m.m)

    def step(self, state: FilterState, s: SensorSample) -> FilterState:
        """One filter tick: validate the sample, predict with the IMU, correct with the legs and wheels.

        Rejected (and counted): a non-finite or non-unit IMU sample, or non-finite encoders
        (`non_finite`); an IMU sample bit-identical to the last accepted one (`stale_imu`); a
        wheel angle step beyond the speed limit, or a wheel speed beyond 1.5 times it
        (`wheel_jump`). Without the IMU the filter predicts at constant velocity with the last
        good orientation; without the encoders it skips the correction. Until the first sample with
        both, nothing is estimated. While the noise gains xi stay those of a settled gain (it
        stopped changing), P and K are held and only the mean is updated (steady state). A state
        that would turn non-finite is not taken (counted as `non_finite`).
        """
        post = np.empty(self.size)
        self.step_into(state.vec, _f64(s.imu_orientation), _f64(s.imu_angular_velocity),
                       _f64(s.imu_linear_acceleration), _f64(s.leg_joint_position), _f64(s.leg_joint_velocity),
                       _f64(s.wheel_position), _f64(s.wheel_velocity), _f64(s.contact_schedule), post)
        return FilterState(post, self.model.n, self.model.m)

    def outputs(self, state: FilterState) -> tuple[np.ndarray, np.ndarray]:
        """(estimated_state in the layout of model/estimated_state.py, diagnostics: rejected sample
        counts by REJECTION_CAUSES, then their total) of a state."""
        out, diag = np.empty(ESTIMATE_SIZE), np.empty(DIAGNOSTICS_SIZE)
        self.outputs_into(state.vec, out, diag)
        return out, diag

    def estimate(self, state: FilterState) -> np.ndarray:
        """The estimated_state vector of a state (`outputs`)."""
        return self.outputs(state)[0]

    def diagnostics(self, state: FilterState) -> np.ndarray:
        """The diagnostics vector of a state (`outputs`)."""
        return self.outputs(state)[1]
