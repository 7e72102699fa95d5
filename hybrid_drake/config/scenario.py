"""The scenario YAML of DESIGN.md as typed dataclasses, loaded strictly.

`load_scenario(path, overrides)` reads the file, applies `--set key=value` overrides to
the plain data (the caller's objects are never mutated), then builds the dataclasses;
every problem is a ConfigError naming the file, the key and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from hybrid_drake.config.controller_config import ControllerConfig, controller_defaults
from hybrid_drake.config.sensors_config import SensorsConfig
from hybrid_drake.config.typed_yaml import ConfigError, load_typed, merge, read_yaml, set_override


def _vec(value: list[float] | None, n: int, key: str) -> list[tuple[str, str]]:
    if value is not None and len(value) != n:
        return [(key, f"needs {n} numbers, got {len(value)}")]
    if value is not None and not all(math.isfinite(v) for v in value):
        return [(key, "must be finite numbers")]
    return []


@dataclass
class PlantConfig:
    time_step: float = 0.001  # s; discrete MultibodyPlant step (1-2 kHz, DESIGN.md)
    contact_model: Literal["point", "hydroelastic_with_fallback"] = "point"
    # SAP family only: TAMSI ignores the actuator PD gains the joint drivers rely on.
    discrete_contact_approximation: Literal["sap", "lagged", "similar"] = "lagged"
    friction: float = 0.8  # Coulomb friction of wheels and ground

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not 0.0 < self.time_step <= 0.002:
            out.append(("time_step", "must be in (0, 0.002] s (the plant runs at 500 Hz or faster)"))
        if self.friction <= 0.0:
            out.append(("friction", "must be positive"))
        return out


@dataclass
class Obstacle:
    center: list[float]  # m, world frame
    size: list[float]  # m, box edge lengths
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad

    def check(self) -> list[tuple[str, str]]:
        out = _vec(self.center, 3, "center") + _vec(self.size, 3, "size") + _vec(self.rpy, 3, "rpy")
        if not out and min(self.size) <= 0.0:
            out.append(("size", f"every edge must be > 0 m, got {self.size}"))
        return out


@dataclass
class Terrain:
    obstacles: list[Obstacle] = field(default_factory=list)


@dataclass
class Disturbance:
    """An external wrench on the body, world frame, applied at the body origin."""

    start: float  # s
    duration: float  # s
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # N
    torque: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # N m

    def check(self) -> list[tuple[str, str]]:
        out = _vec(self.force, 3, "force") + _vec(self.torque, 3, "torque")
        if self.start < 0.0:
            out.append(("start", "must be >= 0 s"))
        if self.duration <= 0.0:
            out.append(("duration", "must be > 0 s"))
        return out


@dataclass
class SensorFault:
    """A sensor that fails for a while: its port reads `value` (NaN by default) from start on."""

    port: Literal["imu_orientation", "imu_angular_velocity", "imu_linear_acceleration", "leg_joint_position",
                  "leg_joint_velocity", "wheel_position", "wheel_velocity"]
    start: float  # s
    duration: float  # s
    value: Literal["nan", "zero", "inf"] = "nan"

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not 0.0 <= self.start <= 1e4:
            out.append(("start", "must be in [0, 1e4] s"))
        if not 0.0 < self.duration <= 1e4:
            out.append(("duration", "must be in (0, 1e4] s"))
        return out


@dataclass
class PoseOffset:
    rpy: list[float] | None = None  # rad, theta_off^user (thesis 5.1.1)
    height: float | None = None  # m, h_off

    def check(self) -> list[tuple[str, str]]:
        return _vec(self.rpy, 3, "rpy")


BEHAVIORS = ("drive_step", "jump")
# The gaits a command may name; planning/gaits.py holds their tables (a test keeps the two equal).
GAIT_NAMES = ("stand", "trot", "bound", "pronk", "pace", "walk", "amble", "gallop")


@dataclass
class CommandEntry:
    """One timeline entry: from time t on, the keys it names take these values."""

    t: float  # s
    behavior: Literal["drive_step", "jump"] | None = None
    gait: str | None = None
    # Dynamic character of the gait (Figure 5.5), d_g = 2 gait_character - 1: 0 longest contact (static),
    # 0.5 the gait table as it is (the default), 1 longest swing (dynamic); see planning/contact_planner.py.
    gait_character: float | None = None
    drive_velocity: list[float] | None = None  # m/s, v_d^user, yaw frame (x, y)
    step_velocity: list[float] | None = None  # m/s, v_g^user, yaw frame (x, y)
    yaw_rate: float | None = None  # rad/s
    jump_height: float | None = None  # m, h_J
    pose_offset: PoseOffset | None = None

    def check(self) -> list[tuple[str, str]]:
        out = _vec(self.drive_velocity, 2, "drive_velocity") + _vec(self.step_velocity, 2, "step_velocity")
        if self.t < 0.0:
            out.append(("t", "must be >= 0 s"))
        if self.gait is not None and self.gait not in GAIT_NAMES:
            out.append(("gait", f"{self.gait!r} is not a gait; allowed: {', '.join(GAIT_NAMES)}"))
        if self.gait_character is not None and not 0.0 <= self.gait_character <= 1.0:
            out.append(("gait_character", "must be in [0, 1]"))
        if self.jump_height is not None and not 0.0 <= self.jump_height <= 0.5:
            out.append(("jump_height", "must be in [0, 0.5] m"))
        return out


@dataclass
class EstimatorChoice:
    """Which estimator variant feeds the controller; the other runs beside it as the shadow.
    Its parameters are the `controller.estimator` section."""

    variant: Literal["wheel_aware", "baseline"] = "wheel_aware"


@dataclass
class Expect:
    """Checks on metrics.json; each is skipped when null."""

    fell: bool | None = None
    min_distance_m: float | None = None
    max_distance_m: float | None = None
    max_tilt_deg: float | None = None
    max_velocity_tracking_rmse_mps: float | None = None
    max_estimator_position_rmse_m: float | None = None
    max_final_base_height_m: float | None = None
    min_final_base_height_m: float | None = None
    max_faults: int | None = None  # latched faults in metrics.json `faults`
    min_faults: int | None = None  # a scenario that injects a fault expects it to be caught
    min_obstacle_contact_s: float | None = None  # the robot touched an obstacle this long


@dataclass
class Scenario:
    name: str
    duration: float  # s of simulated time
    seed: int = 0
    robot: str = "wheeled_mini_cheetah"  # folder under models/
    plant: PlantConfig = field(default_factory=PlantConfig)
    terrain: Terrain = field(default_factory=Terrain)
    disturbances: list[Disturbance] = field(default_factory=list)
    sensor_faults: list[SensorFault] = field(default_factory=list)  # injected between sensors and controller
    commands: list[CommandEntry] = field(default_factory=list)
    # The robot's controller.yaml with this mapping layered on top (load_scenario does the layering).
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    estimator: EstimatorChoice = field(default_factory=EstimatorChoice)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)  # how the simulated sensors err
    expect: Expect = field(default_factory=Expect)

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not self.duration > 0.0:
            out.append(("duration", f"must be > 0 s, got {self.duration}"))
        times = [c.t for c in self.commands]
        if times != sorted(times):
            out.append(("commands", "entries must be in increasing t"))
        return out


def load_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Reads a scenario file, applies `--set` overrides, layers its `controller:` over the robot's
    controller.yaml, validates everything; raises ConfigError naming this file and the key."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        data = {} if data is None else data
    for assignment in overrides:
        data = set_override(data, assignment, str(path))
    if isinstance(data, dict):
        data = dict(data)
        robot = data.get("robot", Scenario.robot)
        if not isinstance(robot, str):
            raise ConfigError(path, "robot", f"must be a string, got {robot!r}")
        user = data.get("controller") or {}
        if not isinstance(user, dict):
            raise ConfigError(path, "controller", f"must be a mapping, got {user!r}")
        data["controller"] = merge(controller_defaults(robot), user)
        variant = (data.get("estimator") or {}).get("variant") if isinstance(data.get("estimator"), dict) else None
        if variant is not None:  # the scenario's choice selects the variant the controller's estimator runs
            data["controller"] = merge(data["controller"], {"estimator": {"variant": variant}})
    return load_typed(Scenario, data, path)
