"""Controller configuration: the robot's defaults (models/<robot>/controller.yaml) with the
scenario's `controller:` overrides layered on top, loaded strictly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hybrid_drake.resources import robot_dir
from hybrid_drake.typed_yaml import load_typed, merge, read_yaml


@dataclass
class Rates:
    estimator_hz: float = 500.0  # thesis 4.1 / 5.5: estimator and WBIC at 500 Hz
    wbic_hz: float = 500.0
    mpc_hz: float = 80.0  # thesis 6: MPC above 80 Hz
    planner_hz: float = 80.0  # trajectory/contact planner and input modifier run with the MPC

    def check(self) -> list[tuple[str, str]]:
        return [(k, "must be > 0 Hz") for k, v in vars(self).items() if v <= 0.0]


@dataclass
class JointGains:
    """Joint PD of the motor drivers (the plant's actuator PD in simulation)."""

    kp_leg: list[float] = field(default_factory=lambda: [60.0, 60.0, 60.0])  # N m/rad (abad, hip, knee)
    kd_leg: list[float] = field(default_factory=lambda: [1.5, 1.5, 1.5])  # N m s/rad
    kd_wheel: float = 0.4  # N m s/rad, wheel velocity loop (ODrive velocity mode)

    def check(self) -> list[tuple[str, str]]:
        out = []
        for key in ("kp_leg", "kd_leg"):
            v = getattr(self, key)
            if len(v) != 3 or min(v) < 0.0:
                out.append((key, "needs 3 non-negative gains (abad, hip, knee)"))
        if self.kd_wheel <= 0.0:
            out.append(("kd_wheel", "must be > 0"))
        return out


@dataclass
class StandHoldConfig:
    """Stand-up and hold behaviour (start-up, and fallback on a controller fault)."""

    stand_up_duration: float = 1.0  # s, rest pose -> default pose along a smooth ramp
    gravity_feedforward: bool = True  # add -J^T f with f = m g / 4 per wheel

    def check(self) -> list[tuple[str, str]]:
        out = []
        if self.stand_up_duration <= 0.0:
            out.append(("stand_up_duration", "must be > 0 s"))
        return out


@dataclass
class InputModifierConfig:
    """Eq. 5.1-5.5 filter parameters (yaw frame)."""

    beta: float = 0.1  # filter value of Eq. 5.1 per planner tick: 0.125 s time constant at 80 Hz
    v_max_drive: float = 3.5  # m/s; wheeled ANYmal drives to 4 m/s, our wheels top at 11 m/s
    a_max_drive: float = 2.0  # m/s^2; 4 wheels x 2.1 N m / 0.05 m / 12.5 kg = 13 m/s^2 peak
    v_max_step: float = 1.5  # m/s
    a_max_step: float = 2.0  # m/s^2
    v_max_yaw: float = 2.0  # rad/s
    a_max_yaw: float = 4.0  # rad/s^2
    # Velocity errors that ask for the full acceleration (see input_modifier.filter_velocity).
    err_scale_drive: float = 0.3  # m/s
    err_scale_step: float = 0.3  # m/s
    err_scale_yaw: float = 0.5  # rad/s
    pose_rate_rpy: float = 0.5  # rad/s, theta_dot_max (Eq. 5.5)
    pose_rate_height: float = 0.15  # m/s, p_dot_max (Eq. 5.4)
    max_rpy: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.4])  # rad, posture limits
    height_range: list[float] = field(default_factory=lambda: [-0.1, 0.05])  # m, h_off limits

    def check(self) -> list[tuple[str, str]]:
        out = [(k, "must be > 0") for k, v in vars(self).items() if isinstance(v, float) and v <= 0.0]
        if not 0.0 < self.beta <= 1.0:
            out.append(("beta", "must be in (0, 1]"))
        return out


@dataclass
class ControllerConfig:
    rates: Rates = field(default_factory=Rates)
    gains: JointGains = field(default_factory=JointGains)
    hold: StandHoldConfig = field(default_factory=StandHoldConfig)
    input_modifier: InputModifierConfig = field(default_factory=InputModifierConfig)


def load_controller_config(robot: str, overrides: dict | None = None, source: str | None = None) -> ControllerConfig:
    """The robot's controller.yaml, with `overrides` (a scenario's `controller:` mapping) on top."""
    path = robot_dir(robot) / "controller.yaml"
    defaults = read_yaml(path) or {}
    config = load_typed(ControllerConfig, defaults, path)  # the defaults file must be valid on its own
    if not overrides:
        return config
    return load_typed(ControllerConfig, merge(defaults, overrides), source, prefix="controller")
