"""Typed configuration of the state estimator (thesis 4.3): the Kalman filter's noise figures
and the contact-probability shape of Eq. 4.9. The `controller.estimator` section.

Which variant runs, and whether the other runs beside it, is not here: it is the scenario's (and the
hardware config's) `estimator:` section, `EstimatorChoice`, the one place it is written.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from hybrid_drake.config.typed_yaml import FROM

EstimatorVariant = Literal["wheel_aware", "baseline"]


@dataclass(frozen=True)
class ContactProbabilityParams:
    """mu / sigma of Eq. 4.9 (phase units, 0..1 of the sub-phase).

    The thesis gives only the shape (Figure 4.4). Chosen: the switches are expected 5 % of a
    sub-phase inside its ends (mu = 0.05 / 0.95), so that a touch-down is trusted only after
    it has happened and a lift-off is distrusted shortly before it; sigma = 0.05 makes the
    probability reach 0.98 by 15 % into the stance. The same values for stance and swing.
    """

    mu_c0: float = 0.05  # expected phase of the touch-down within the contact sub-phase
    mu_c1: float = 0.95  # expected phase of the lift-off within the contact sub-phase
    mu_s0: float = 0.05  # expected phase of the lift-off within the swing sub-phase (mu_c0-bar)
    mu_s1: float = 0.95  # expected phase of the touch-down within the swing sub-phase (mu_c1-bar)
    sigma_c0: float = 0.05
    sigma_c1: float = 0.05
    sigma_s0: float = 0.05
    sigma_s1: float = 0.05

    def check(self) -> list[tuple[str, str]]:
        out = [(k, "must be in [0, 1] (phase units)") for k in ("mu_c0", "mu_c1", "mu_s0", "mu_s1")
               if not 0.0 <= getattr(self, k) <= 1.0]
        out += [(k, "must be in (0, 1] (phase units)") for k in ("sigma_c0", "sigma_c1", "sigma_s0", "sigma_s1")
                if not 0.0 < getattr(self, k) <= 1.0]
        return out


@dataclass
class EstimatorConfig:
    """Estimator parameters. Noise figures start from Cheetah-Software's PositionVelocityEstimator
    (reference/mini_cheetah.md) converted to explicit units: process noise is a random-walk
    density (variance per second, Q = value * dt), sensor noise a per-sample variance."""

    # The estimator block's variant: not a key of `controller.estimator`; the loaders fill it in from
    # `estimator.variant` (EstimatorChoice.apply).
    variant: EstimatorVariant = field(default="wheel_aware", metadata={FROM: "estimator.variant"})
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
    # Fault: this many rejected samples in a row (the estimate is dead reckoning). Chosen: 10 ticks,
    # 20 ms at 500 Hz: one bad sample is a transient the filter rides out, 20 ms of none is not.
    max_consecutive_rejections: int = 10
    contact: ContactProbabilityParams = field(default_factory=ContactProbabilityParams)  # Eq. 4.9

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not 0.0 <= self.kappa <= 1e6:
            out.append(("kappa", "must be in [0, 1e6]"))
        if not 9.0 <= self.gravity <= 10.5:
            out.append(("gravity", "must be in [9, 10.5] m/s^2"))
        if not 0.0 <= self.output_lead_s <= 0.05:
            out.append(("output_lead_s", "must be in [0, 0.05] s"))
        if not 1 <= self.max_consecutive_rejections <= 10000:
            out.append(("max_consecutive_rejections", "must be in [1, 10000] ticks"))
        if not 0.0 <= self.wheel_jump_margin_pulses <= 1e3:
            out.append(("wheel_jump_margin_pulses", "must be in [0, 1e3]"))
        for name in ("process_noise_position", "process_noise_velocity", "process_noise_drive_position",
                     "process_noise_drive_velocity", "process_noise_contact", "sensor_noise_contact_position",
                     "sensor_noise_kinematic_velocity", "sensor_noise_drive_velocity",
                     "sensor_noise_contact_height", "initial_position_variance", "initial_velocity_variance",
                     "initial_contact_variance"):
            if not 0.0 < getattr(self, name) <= 1e3:
                out.append((name, "must be in (0, 1e3]"))
        return out


@dataclass
class EstimatorChoice:
    """`estimator:` of a scenario and of a hardware config (the same keys in both): which variant
    feeds the controller, and whether the other runs beside it as the shadow. The variant's
    parameters are the `controller.estimator` section (EstimatorConfig)."""

    variant: EstimatorVariant = "wheel_aware"
    # Run the other variant beside it (metrics.json `estimator_shadow`, null without it; on the robot,
    # diagnostics only). It never steers the robot, so the default is off (issue 10: its 500 Hz update
    # is ~70 ms of CPU per simulated s); the estimator scenarios turn it on.
    shadow: bool = False

    def apply(self, cfg: EstimatorConfig) -> EstimatorConfig:
        """`cfg` running this choice's variant (its only source)."""
        return dataclasses.replace(cfg, variant=self.variant)

