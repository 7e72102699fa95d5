"""The scenario's `sensors:` section: noise, bias, quantisation and filter figures of the
simulated sensors (hybrid_drake/sim/sensors.py), loaded strictly like the rest of the scenario.

The defaults are the figures the simulation has always used. Robot properties stay in
models/<robot>/params.yaml (the Hall encoders' pulses per revolution, the IMU frame); this
section says only how the simulated sensors err. Ranges are written `not lo <= v <= hi` so a
NaN fails them too.
"""

from __future__ import annotations

from dataclasses import dataclass, field


def _in_range(key: str, value: float, lo: float, hi: float, unit: str) -> list[tuple[str, str]]:
    return [] if lo <= value <= hi else [(key, f"must be in [{lo:g}, {hi:g}] {unit}, got {value}")]


def _vector_in_range(key: str, value: list[float], lo: float, hi: float, unit: str) -> list[tuple[str, str]]:
    if len(value) != 3 or not all(lo <= v <= hi for v in value):
        return [(key, f"needs 3 numbers in [{lo:g}, {hi:g}] {unit} (IMU frame x, y, z), got {value}")]
    return []


@dataclass
class ImuNoise:
    """The IMU's gyroscope and accelerometer errors (orientation is reported exactly)."""

    gyro_noise: float = 0.002  # rad/s, std of white noise per axis per sample
    accel_noise: float = 0.02  # m/s^2, std of white noise per axis per sample
    gyro_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad/s, constant
    accel_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m/s^2, constant

    def check(self) -> list[tuple[str, str]]:
        # Upper bounds: well past any MEMS IMU (the 3DM-GX5 is ~0.005 rad/s, 0.01 m/s^2 at 500 Hz).
        return (_in_range("gyro_noise", self.gyro_noise, 0.0, 1.0, "rad/s")
                + _in_range("accel_noise", self.accel_noise, 0.0, 10.0, "m/s^2")
                + _vector_in_range("gyro_bias", self.gyro_bias, -1.0, 1.0, "rad/s")
                + _vector_in_range("accel_bias", self.accel_bias, -5.0, 5.0, "m/s^2"))


@dataclass
class JointEncoderNoise:
    """The leg joint encoders (position) and the drives' velocity estimate."""

    position_noise: float = 0.0  # rad, std of white noise per sample (the drives' 14-bit encoders: ~0)
    velocity_noise: float = 0.01  # rad/s, std of white noise per sample
    position_resolution: float = 0.0  # rad, one encoder count (0: not quantised)

    def check(self) -> list[tuple[str, str]]:
        return (_in_range("position_noise", self.position_noise, 0.0, 0.1, "rad")
                + _in_range("velocity_noise", self.velocity_noise, 0.0, 10.0, "rad/s")
                + _in_range("position_resolution", self.position_resolution, 0.0, 0.1, "rad"))


@dataclass
class WheelEncoderFilter:
    """The wheels' velocity estimate from the Hall counts (the count itself is params.yaml's)."""

    # rad/s; critically damped PLL on the counts. The ODrive default (1000) is tuned for fine
    # encoders; with 84 pulses per revolution 100 keeps the velocity's count ripple small.
    # The discrete loop is stable while bandwidth x estimator period < 0.9 (sim/plant.py checks).
    pll_bandwidth: float = 100.0

    def check(self) -> list[tuple[str, str]]:
        return _in_range("pll_bandwidth", self.pll_bandwidth, 1.0, 1000.0, "rad/s")


@dataclass
class TerrainNoise:
    """The terrain sensor's errors (sim/terrain_sensor.py; a depth camera on the robot)."""

    height_noise: float = 0.005  # m, std of white noise per profile sample (a depth camera at ~1 m: ~5 mm)
    rate_hz: float = 20.0  # Hz, profiles per second (a depth camera's 15-30 frames)

    def check(self) -> list[tuple[str, str]]:
        return (_in_range("height_noise", self.height_noise, 0.0, 0.1, "m")
                + _in_range("rate_hz", self.rate_hz, 1.0, 200.0, "Hz"))


@dataclass
class SensorsConfig:
    terrain: TerrainNoise = field(default_factory=TerrainNoise)
    imu: ImuNoise = field(default_factory=ImuNoise)
    joint_encoders: JointEncoderNoise = field(default_factory=JointEncoderNoise)
    wheel_encoders: WheelEncoderFilter = field(default_factory=WheelEncoderFilter)
