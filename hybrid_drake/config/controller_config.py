"""The one typed controller configuration: the robot's defaults (models/<robot>/controller.yaml)
with the scenario's `controller:` overrides layered on top, loaded strictly.

Sections: rates, gains (the drives' joint PD, in simulation and on the robot), hold,
input_modifier, estimator, planner, footstep, mpc, wbic, assistant (config/locomotion_config.py);
jump (config/jump_config.py: driving-jumping and its trigger, issue #12).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hybrid_drake.config.estimator_config import EstimatorChoice, EstimatorConfig
from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.config.locomotion_config import (
    AssistantConfig,
    FootstepConfig,
    MpcConfig,
    PlannerConfig,
    WbicConfig,
)
from hybrid_drake.config.resources import robot_dir
from hybrid_drake.config.strict_yaml import short_repr
from hybrid_drake.config.typed_yaml import ConfigError, load_typed, merge, read_yaml


@dataclass
class Rates:
    estimator_hz: float = 500.0  # thesis 4.1 / 5.5: estimator and WBIC at 500 Hz
    wbic_hz: float = 500.0
    mpc_hz: float = 80.0  # thesis 6: MPC above 80 Hz
    planner_hz: float = 80.0  # trajectory/contact planner and input modifier run with the MPC
    # Offset between the periodic events of sensors -> estimator -> hold/WBIC -> arbiter, so a
    # sensor sample reaches the joint command within one control period instead of one period
    # per block (Drake updates simultaneous events from the same pre-update state). Chosen 0.1 ms:
    # the seven stages of diagrams/locomotion.py STAGES fit inside the plant's 1 ms step.
    event_stagger_s: float = 1e-4

    def check(self) -> list[tuple[str, str]]:
        # A plant at 1-2 kHz bounds every controller rate; below 1 Hz nothing is controlled.
        out = [(k, "must be in [1, 2000] Hz") for k, v in vars(self).items()
               if k.endswith("_hz") and not 1.0 <= v <= 2000.0]
        if not 0.0 <= self.event_stagger_s <= 1.25e-4:
            out.append(("event_stagger_s", "must be in [0, 0.000125] s (8 stages within 1 ms)"))
        return out


@dataclass
class JointGains:
    """Joint PD of the motor drivers (the plant's actuator PD in simulation)."""

    kp_leg: list[float] = field(default_factory=lambda: [60.0, 60.0, 60.0])  # N m/rad (abad, hip, knee)
    kd_leg: list[float] = field(default_factory=lambda: [1.5, 1.5, 1.5])  # N m s/rad
    kd_wheel: float = 0.4  # N m s/rad, wheel velocity loop (ODrive velocity mode)

    def check(self) -> list[tuple[str, str]]:
        out = []
        for key, hi in (("kp_leg", 500.0), ("kd_leg", 50.0)):
            v = getattr(self, key)
            if len(v) != 3 or not all(0.0 <= g <= hi for g in v):
                out.append((key, f"needs 3 gains in [0, {hi:g}] (abad, hip, knee)"))
        if not 0.0 < self.kd_wheel <= 10.0:
            out.append(("kd_wheel", "must be in (0, 10] N m s/rad"))
        return out

    def per_joint(self, n_legs: int = 4) -> tuple[list[float], list[float]]:
        """(kp, kd) of every joint, leg-major (abad, hip, knee, wheel): RobotModel.joint_names order.
        Wheels have no position loop (kp 0): the drives run them in velocity mode."""
        kp = [*self.kp_leg, 0.0] * n_legs
        kd = [*self.kd_leg, self.kd_wheel] * n_legs
        return kp, kd


@dataclass
class StandHoldConfig:
    """Stand-up and hold behaviour (start-up, and fallback on a controller fault)."""

    stand_up_duration: float = 1.0  # s, rest pose -> default pose along a smooth ramp
    gravity_feedforward: bool = True  # add -J^T f with f = m g / 4 per wheel
    # s, the arbiter blends the hold command into the locomotion command over this time after the
    # stand-up, so no joint command jumps (chosen: a quarter second, a few WBIC settling times).
    handover_s: float = 0.25

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not 0.05 <= self.stand_up_duration <= 60.0:
            out.append(("stand_up_duration", "must be in [0.05, 60] s"))
        if not 0.0 <= self.handover_s <= 5.0:
            out.append(("handover_s", "must be in [0, 5] s"))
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
        out = [(k, "must be in (0, 100]") for k, v in vars(self).items()
               if isinstance(v, float) and not 0.0 < v <= 100.0]
        if not 0.0 < self.beta <= 1.0:
            out.append(("beta", "must be in (0, 1]"))
        if len(self.max_rpy) != 3 or not all(0.0 <= a <= 1.0 for a in self.max_rpy):
            out.append(("max_rpy", "needs 3 angles in [0, 1] rad"))
        lo_hi = self.height_range
        if len(lo_hi) != 2 or not -0.2 <= lo_hi[0] <= 0.0 <= lo_hi[1] <= 0.1:
            out.append(("height_range", "needs [low, high] with -0.2 <= low <= 0 <= high <= 0.1 m"))
        return out


@dataclass
class WheelConfig:
    """The wheel velocity loop beyond the D gain (gains.kd_wheel), as an ODrive runs it: a
    velocity integrator and a torque feed-forward. Joint side; the wheels are direct drive."""

    # N m/rad, ODrive vel_integrator_gain. With kd_wheel 0.4 on the ~0.008 kg m^2 a wheel carries
    # (a quarter of 12.5 kg at 0.05 m) the D loop closes at ~50 rad/s; the PI zero ki/kd = 10 rad/s
    # sits a factor 5 below it, so the integrator removes steady errors in ~0.1 s without ringing.
    ki: float = 4.0
    # rad, bound on the integrated speed error (anti-windup): ki * 0.5 = 2 N m, the motor's 2.1 N m
    # peak, and well above one Hall count (2 pi / 84 = 0.075 rad) of the position it is held to.
    integrator_limit: float = 0.5
    feedforward: bool = True  # add the URDF wheel joint damping * v_des to the wheel torque

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not 0.0 <= self.ki <= 100.0:
            out.append(("ki", "must be in [0, 100] N m/rad"))
        if not 0.1 <= self.integrator_limit <= 10.0:
            out.append(("integrator_limit", "must be in [0.1, 10] rad (above a Hall count, 0.075 rad)"))
        return out


@dataclass
class ControllerConfig:
    rates: Rates = field(default_factory=Rates)
    gains: JointGains = field(default_factory=JointGains)
    hold: StandHoldConfig = field(default_factory=StandHoldConfig)
    input_modifier: InputModifierConfig = field(default_factory=InputModifierConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)  # thesis 4.3
    wheel: WheelConfig = field(default_factory=WheelConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)  # 5.1.2, 5.1.3
    footstep: FootstepConfig = field(default_factory=FootstepConfig)  # 5.2
    mpc: MpcConfig = field(default_factory=MpcConfig)  # 5.4
    wbic: WbicConfig = field(default_factory=WbicConfig)  # 5.5, 5.6
    assistant: AssistantConfig = field(default_factory=AssistantConfig)  # 5.3, issue #11
    jump: JumpConfig = field(default_factory=JumpConfig)  # 5.1.2, 5.1.3, 5.2.3, issue #12


def controller_defaults(robot: str) -> dict:
    """The robot's controller.yaml as plain data, checked on its own (errors name that file)."""
    path = robot_dir(robot) / "controller.yaml"
    defaults = read_yaml(path) or {}
    load_typed(ControllerConfig, defaults, path)
    return defaults


def load_controller_config(robot: str, overrides: dict | None = None, source: str | None = None) -> ControllerConfig:
    """The robot's controller.yaml, with `overrides` (a scenario's `controller:` mapping) on top."""
    defaults = controller_defaults(robot)
    if not overrides:
        return load_typed(ControllerConfig, defaults, robot_dir(robot) / "controller.yaml")
    return load_typed(ControllerConfig, merge(defaults, overrides), source, prefix="controller")


def layer_controller(data: Any, path: str | Path, default_robot: str | None = None) -> Any:
    """A scenario's or a hardware config's parsed top level (a copy of it) with its `controller:`
    mapping layered over its robot's controller.yaml: the one way both get their controller tree.
    `robot` must name a model folder, `controller` be a mapping (or absent/null); ConfigErrors name
    `path`. Data that is not a mapping, or names no robot, is left to the typed load to refuse."""
    if not isinstance(data, dict):
        return data
    robot = data.get("robot", default_robot)
    if robot is None:
        return data
    robot_dir(robot, path)
    user = data.get("controller")
    if user is None:
        user = {}
    elif not isinstance(user, dict):
        raise ConfigError(path, "controller", f"must be a mapping (overrides of models/{robot}/controller.yaml), "
                                              f"got {short_repr(user)}")
    return {**data, "controller": merge(controller_defaults(robot), user)}


def choose_estimator(cfg: ControllerConfig, choice: EstimatorChoice) -> ControllerConfig:
    """`cfg` whose estimator runs `choice.variant` (the `estimator:` section: its only source)."""
    return dataclasses.replace(cfg, estimator=choice.apply(cfg.estimator))
