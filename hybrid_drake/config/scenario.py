"""The scenario YAML of DESIGN.md as typed dataclasses, loaded strictly.

`load_scenario(path, overrides)` reads the file, applies `--set key=value` overrides to
the plain data (the caller's objects are never mutated), then builds the dataclasses;
every problem is a ConfigError naming the file, the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

from hybrid_drake.config.controller_config import ControllerConfig, choose_estimator, layer_controller
from hybrid_drake.config.estimator_config import EstimatorChoice
from hybrid_drake.config.resources import SAFE_NAME
from hybrid_drake.config.sensors_config import SensorsConfig
from hybrid_drake.config.strict_yaml import short_repr
from hybrid_drake.config.typed_yaml import load_typed, read_yaml, set_override

# Ranges wide enough for any meaningful scenario, narrow enough that nothing downstream hangs
# (a 1e300 s duration) or overflows. The typed loader already rejects NaN and inf.
MAX_TIME_S = 1e4  # command times, disturbance start and length
# A run of a few log samples (2 ms apart) at least: the metrics need two (1e-12 s divided by zero).
MIN_DURATION_S = 0.01
MAX_DURATION_S = 600.0
# The plant at 10 kHz at most: 10x the step every result is made with, 6 million steps in the longest
# run. A 1e-9 s step was accepted and then ran for ever.
MIN_TIME_STEP_S = 1e-4
MAX_TIME_STEP_S = 0.002  # 500 Hz, the controller's rate
MAX_COORD_M = 1e4
MAX_ITEMS = 10_000  # commands, obstacles, disturbances


def _vec(value: list[float] | None, n: int, key: str, bound: float | None = None,
         unit: str = "") -> list[tuple[str, str]]:
    """A length-n vector; with `bound`, every |component| <= bound."""
    if value is not None and len(value) != n:
        return [(key, f"needs {n} numbers, got {len(value)}")]
    if value is not None and not all(math.isfinite(v) for v in value):
        return [(key, "must be finite numbers")]
    if value is not None and bound is not None and not all(abs(v) <= bound for v in value):
        return [(key, f"every component must be within +-{bound:g}{unit}")]
    return []


def _within(value: float | None, lo: float, hi: float, key: str, unit: str = "", *,
            open_low: bool = False) -> list[tuple[str, str]]:
    """[lo, hi] (or (lo, hi] with open_low) for a set value; None passes."""
    if value is None or (lo < value <= hi if open_low else lo <= value <= hi):
        return []
    return [(key, f"must be in {'(' if open_low else '['}{lo:g}, {hi:g}]{unit}, got {value:g}")]


def _count(items: list, key: str) -> list[tuple[str, str]]:
    return [(key, f"at most {MAX_ITEMS} entries, got {len(items)}")] if len(items) > MAX_ITEMS else []


# The tire's collision geometry (issue 10; models/<robot>/README.md has cost and accuracy): the
# torus as a convex hull, the model of record, or a spheroid fitted to it (0.6x the plant's cost,
# within 1 mm of Eq. 4.4 over the abad range). Each is a URDF of the model folder (params.yaml).
TireCollision = Literal["hull", "spheroid"]
TIRE_COLLISIONS = get_args(TireCollision)


@dataclass
class PlantConfig:
    # s; discrete MultibodyPlant step (1-2 kHz, DESIGN.md). Every scenario's results are made at 1 ms;
    # 2 ms keeps 5 of 28 (README.md, docs/plant_step.md: `hybrid-drake compare`).
    time_step: float = 0.001
    contact_model: Literal["point", "hydroelastic_with_fallback"] = "point"
    # SAP family only: TAMSI ignores the actuator PD gains the joint drivers rely on.
    discrete_contact_approximation: Literal["sap", "lagged", "similar"] = "lagged"
    friction: float = 0.8  # Coulomb friction of wheels and ground
    # "hull": every scenario's results were made with it; "spheroid" changes 5 of 28 (README.md).
    tire_collision: TireCollision = "hull"

    def check(self) -> list[tuple[str, str]]:
        return (_within(self.time_step, MIN_TIME_STEP_S, MAX_TIME_STEP_S, "time_step",
                        " s (the plant at 500 Hz to 10 kHz)")
                + _within(self.friction, 0.0, 5.0, "friction", open_low=True))


@dataclass
class Obstacle:
    center: list[float]  # m, world frame
    size: list[float]  # m, box edge lengths
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad

    def check(self) -> list[tuple[str, str]]:
        out = (_vec(self.center, 3, "center", MAX_COORD_M, " m") + _vec(self.size, 3, "size")
               + _vec(self.rpy, 3, "rpy", math.tau, " rad"))
        if not out and not all(0.0 < e <= 100.0 for e in self.size):
            out.append(("size", f"every edge must be > 0 m and <= 100 m, got {self.size}"))
        return out


@dataclass
class Terrain:
    obstacles: list[Obstacle] = field(default_factory=list)

    def check(self) -> list[tuple[str, str]]:
        return _count(self.obstacles, "obstacles")


@dataclass
class Disturbance:
    """An external wrench on the body, world frame, applied at the body origin."""

    start: float  # s
    duration: float  # s
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # N
    torque: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # N m

    def check(self) -> list[tuple[str, str]]:
        return (_vec(self.force, 3, "force", 1e4, " N") + _vec(self.torque, 3, "torque", 1e3, " N m")
                + _within(self.start, 0.0, MAX_TIME_S, "start", " s")
                + _within(self.duration, 0.0, MAX_TIME_S, "duration", " s", open_low=True))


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
        return _vec(self.rpy, 3, "rpy", 1.0, " rad") + _within(self.height, -0.3, 0.3, "height", " m")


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
        out = (_vec(self.drive_velocity, 2, "drive_velocity", 20.0, " m/s")
               + _vec(self.step_velocity, 2, "step_velocity", 20.0, " m/s")
               + _within(self.t, 0.0, MAX_TIME_S, "t", " s")
               + _within(self.yaw_rate, -20.0, 20.0, "yaw_rate", " rad/s"))
        if self.gait is not None and self.gait not in GAIT_NAMES:
            out.append(("gait", f"{short_repr(self.gait)} is not a gait; allowed: {', '.join(GAIT_NAMES)}"))
        if self.gait_character is not None and not 0.0 <= self.gait_character <= 1.0:
            out.append(("gait_character", "must be in [0, 1]"))
        if self.jump_height is not None and not 0.0 <= self.jump_height <= 0.5:
            out.append(("jump_height", "must be in [0, 0.5] m"))
        return out


def check_timeline(commands: list[CommandEntry]) -> list[tuple[str, str]]:
    """The problems of a `commands:` timeline as a whole, a scenario's or a hardware run's."""
    times = [c.t for c in commands]  # finite: the loader rejects NaN
    out = _count(commands, "commands")
    if any(b < a for a, b in zip(times, times[1:], strict=False)):
        out.append(("commands", "entries must be in increasing t"))
    return out


@dataclass
class Expect:
    """Checks on metrics.json; each is skipped when null."""

    fell: bool | None = None
    min_distance_m: float | None = None
    max_distance_m: float | None = None
    max_tilt_deg: float | None = None
    max_velocity_tracking_rmse_mps: float | None = None
    # |mean forward speed - command| / command in %, once the constant drive command has settled
    max_speed_error_pct: float | None = None
    max_estimator_position_rmse_m: float | None = None
    max_final_base_height_m: float | None = None
    min_final_base_height_m: float | None = None
    max_yaw_rate_rmse_radps: float | None = None  # commanded vs true yaw rate, after stand-up
    max_pose_angle_error_deg: float | None = None  # pose offsets held still: worst mean angle error
    max_pose_height_error_m: float | None = None  # ... and height error (metrics pose_tracking)
    min_final_yaw_rad: float | None = None
    max_final_yaw_rad: float | None = None
    max_final_abs_y_m: float | None = None  # |final y| of the base: walked the commanded direction
    # selected estimator's position RMSE over the shadow's (the wheel-aware against the baseline)
    max_estimator_to_shadow_rmse_ratio: float | None = None
    max_faults: int | None = None  # latched faults in metrics.json `faults`
    min_faults: int | None = None  # a scenario that injects a fault expects it to be caught
    min_obstacle_contact_s: float | None = None  # the robot touched an obstacle this long
    max_swings: int | None = None  # wheel lift-offs, all legs (metrics swings.total)
    min_swings: int | None = None
    max_leg_work_j: float | None = None  # J, sum of |tau qdot| dt over the leg joints (metrics work_j.legs)
    max_track_error_m: float | None = None  # m, cross-track error against the commanded path, whole run
    # m, the same from 2 s after the last disturbance ended: back on the track
    max_recovered_track_error_m: float | None = None
    max_min_utility: float | None = None  # the driving assistant's smallest leg utility (metrics assistant)
    min_min_utility: float | None = None
    max_swing_height_m: float | None = None  # m, the assistant's highest swing height z_apex (Eq. 5.38)
    min_swing_height_m: float | None = None  # m, ... at least this high
    # Jumps (metrics jump, issue #12): how many ran, the base's rise over h_J (every jump), the tilt
    # around each landing, the wheels' clearance to the obstacles, the forward speed kept.
    min_jump_count: int | None = None
    max_jump_count: int | None = None
    min_jump_rise_ratio: float | None = None
    max_landing_tilt_deg: float | None = None
    min_clearance_m: float | None = None
    min_speed_retained: float | None = None
    # The front-right leg alone (the stuck wheel of Figure 6.5): its smallest utility, its highest
    # z_apex, its lift-offs (metrics assistant.min_utility_per_leg[0], max_swing_height_per_leg_m[0],
    # swings.per_leg[0]).
    max_min_utility_fr: float | None = None
    min_swing_height_fr_m: float | None = None
    min_swings_fr: int | None = None

    def check(self) -> list[tuple[str, str]]:
        ranges = {"min_distance_m": 1e5, "max_distance_m": 1e5, "max_tilt_deg": 180.0,
                  "max_velocity_tracking_rmse_mps": 1e3, "max_estimator_position_rmse_m": 1e3,
                  "max_faults": 1e6, "min_faults": 1e6, "min_obstacle_contact_s": MAX_TIME_S,
                  "max_speed_error_pct": 1e3, "max_yaw_rate_rmse_radps": 1e3, "max_pose_angle_error_deg": 180.0,
                  "max_pose_height_error_m": 10.0, "max_final_abs_y_m": 1e5, "max_estimator_to_shadow_rmse_ratio": 1e6,
                  "max_swings": 1e6, "min_swings": 1e6, "max_leg_work_j": 1e7, "max_track_error_m": 1e5,
                  "max_recovered_track_error_m": 1e5, "max_min_utility": 1.0, "min_min_utility": 1.0,
                  "max_swing_height_m": 1.0, "min_swing_height_m": 1.0, "min_jump_count": 1e6,
                  "max_jump_count": 1e6, "min_jump_rise_ratio": 10.0, "max_landing_tilt_deg": 180.0,
                  "min_speed_retained": 10.0, "max_min_utility_fr": 1.0,
                  "min_swing_height_fr_m": 1.0, "min_swings_fr": 1e6}
        out = [p for k, hi in ranges.items() for p in _within(getattr(self, k), 0.0, hi, k)]
        out += (_within(self.min_final_yaw_rad, -10.0, 10.0, "min_final_yaw_rad", " rad")
                + _within(self.max_final_yaw_rad, -10.0, 10.0, "max_final_yaw_rad", " rad"))
        out += _within(self.min_clearance_m, -1.0, 1.0, "min_clearance_m", " m")
        return (out + _within(self.max_final_base_height_m, -10.0, 10.0, "max_final_base_height_m", " m")
                + _within(self.min_final_base_height_m, -10.0, 10.0, "min_final_base_height_m", " m"))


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
        if not SAFE_NAME.fullmatch(self.name):
            out.append(("name", f"{short_repr(self.name)} is not a safe folder name: 1-64 of A-Z a-z 0-9 _ . -, "
                                "starting with a letter or digit"))
        if not MIN_DURATION_S <= self.duration <= MAX_DURATION_S:
            out.append(("duration", f"must be >= {MIN_DURATION_S:g} s and <= {MAX_DURATION_S:g} s, "
                                    f"got {self.duration:g}"))
        if not 0 <= self.seed <= 2**31 - 1:
            out.append(("seed", "must be in [0, 2**31 - 1]"))
        return (out + check_timeline(self.commands) + _count(self.disturbances, "disturbances")
                + _count(self.sensor_faults, "sensor_faults"))


def load_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Reads a scenario file, applies `--set` overrides, layers its `controller:` over the robot's
    controller.yaml, validates everything; raises ConfigError naming this file and the key."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        data = {} if data is None else data
    for assignment in overrides:
        data = set_override(data, assignment, str(path))
    sc = load_typed(Scenario, layer_controller(data, path, Scenario.robot), path)
    return dataclasses.replace(sc, controller=choose_estimator(sc.controller, sc.estimator))
