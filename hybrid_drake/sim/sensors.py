"""The sensors a real robot has, each its own system, sampled at the estimator rate.

They read only what the sensor would see: the IMU reads Drake's accelerometer and
gyroscope (C++), the encoders read joint positions and velocities from the plant state.
Noise is seeded from the scenario and drawn from a counter in the Context, so a run is
reproducible and a Simulator can be re-initialised. The error figures are the scenario's
`sensors:` section (config/sensors_config.py), passed in by sim/plant.py add_sensors.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.sensors_config import ImuNoise, JointEncoderNoise
from hybrid_drake.sim.wheel_pll import pll_step

NOISE_TABLE = 4096  # samples of unit white noise per sensor channel, drawn once from the seed


def noise_table(seed: int, salt: int, channels: int) -> np.ndarray:
    """Unit Gaussian noise, (NOISE_TABLE, channels): constant configuration, indexed by the tick in
    the Context, so a run is reproducible and costs no RNG per tick."""
    return np.random.default_rng((seed, salt)).standard_normal((NOISE_TABLE, channels))


class BodyPoseSelector(LeafSystem):
    """Picks one body's pose out of the plant's body poses.

    Input ports:
      body_poses (abstract list of RigidTransform, the plant's output)
    Output ports:
      X_WB (abstract RigidTransform)
    """

    def __init__(self, plant, body_index):
        super().__init__()
        self._index = int(body_index)
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareAbstractOutputPort("X_WB", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context: Context, output) -> None:
        output.set_value(self._poses.Eval(context)[self._index])


class Imu(LeafSystem):
    """Orientation, angular velocity and specific force of the IMU frame, sampled and noisy.

    Input ports:
      X_WB (abstract RigidTransform): pose of the IMU body (orientation comes from it,
        as the robot's IMU reports an attitude estimate).
      angular_velocity (3): from Drake's Gyroscope, IMU frame.
      linear_acceleration (3): from Drake's Accelerometer (specific force), IMU frame.
    Output ports (from discrete state):
      imu_orientation (4: w, x, y, z), imu_angular_velocity (3), imu_linear_acceleration (3).
    """

    def __init__(self, period: float, seed: int, cfg: ImuNoise):
        super().__init__()
        self._noise = noise_table(seed, 1, 6) * np.repeat([cfg.gyro_noise, cfg.accel_noise], 3)
        self._gyro_bias, self._accel_bias = np.array(cfg.gyro_bias), np.array(cfg.accel_bias)
        self._pose = self.DeclareAbstractInputPort("X_WB", AbstractValue.Make(RigidTransform()))
        self._gyro = self.DeclareVectorInputPort("angular_velocity", 3)
        self._accel = self.DeclareVectorInputPort("linear_acceleration", 3)
        self._tick = self.DeclareDiscreteState(1)
        quat = self.DeclareDiscreteState(np.array([1.0, 0.0, 0.0, 0.0]))
        gyro = self.DeclareDiscreteState(3)
        accel = self.DeclareDiscreteState(np.array([0.0, 0.0, 9.81]))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)  # valid before the first tick
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("imu_orientation", quat)
        self.DeclareStateOutputPort("imu_angular_velocity", gyro)
        self.DeclareStateOutputPort("imu_linear_acceleration", accel)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        tick = int(context.get_discrete_state(0).get_value()[0])
        noise = self._noise[tick % NOISE_TABLE]
        state.set_value(0, [tick + 1.0])
        state.set_value(1, self._pose.Eval(context).rotation().ToQuaternion().wxyz())
        state.set_value(2, self._gyro.Eval(context) + self._gyro_bias + noise[:3])
        state.set_value(3, self._accel.Eval(context) + self._accel_bias + noise[3:])


class JointEncoders(LeafSystem):
    """Leg joint encoders (position, velocity), sampled; position optionally noisy and quantised.

    Input ports:
      plant_state (nq + nv): the plant's state; only the leg joints are read.
    Output ports (from discrete state):
      leg_joint_position (12), leg_joint_velocity (12).
    """

    def __init__(self, period: float, q_index: np.ndarray, v_index: np.ndarray, nx: int,
                 seed: int, cfg: JointEncoderNoise):
        super().__init__()
        self._q_index, self._v_index = np.asarray(q_index), np.asarray(v_index)
        # Own salts per channel kind, so enabling position noise leaves the velocity draws as they were.
        self._noise = noise_table(seed, 2, len(v_index)) * cfg.velocity_noise
        self._q_noise = noise_table(seed, 3, len(q_index)) * cfg.position_noise if cfg.position_noise else None
        self._resolution = cfg.position_resolution
        self._x = self.DeclareVectorInputPort("plant_state", nx)
        self._tick = self.DeclareDiscreteState(1)
        q = self.DeclareDiscreteState(len(q_index))
        v = self.DeclareDiscreteState(len(v_index))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("leg_joint_position", q)
        self.DeclareStateOutputPort("leg_joint_velocity", v)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        tick = int(context.get_discrete_state(0).get_value()[0])
        x = self._x.Eval(context)
        state.set_value(0, [tick + 1.0])
        q = x[self._q_index]
        if self._q_noise is not None:
            q = q + self._q_noise[tick % NOISE_TABLE]
        if self._resolution > 0.0:
            q = np.floor(q / self._resolution) * self._resolution
        state.set_value(1, q)
        state.set_value(2, x[self._v_index] + self._noise[tick % NOISE_TABLE])


class WheelEncoders(LeafSystem):
    """Wheel Hall encoders: angle quantised to 2 pi / pulses, velocity from a PLL on the counts.

    The thesis's wheels have 84-pulse Hall sensors; at 500 Hz one count is 37 rad/s of
    velocity, so the velocity comes from a phase-locked loop on the counts, as the ODrive
    wheel drivers estimate it (wheel_pll.py).
    Input ports:
      plant_state (nq + nv)
    Output ports (from discrete state):
      wheel_position (4), wheel_velocity (4).
    """

    def __init__(self, period: float, q_index: np.ndarray, nx: int, pulses_per_rev: int, pll_bandwidth: float):
        super().__init__()
        self._q_index = np.asarray(q_index)
        self._count = 2.0 * np.pi / pulses_per_rev
        self._bandwidth, self._dt = pll_bandwidth, period
        self._x = self.DeclareVectorInputPort("plant_state", nx)
        self._pll = self.DeclareDiscreteState(8)  # PLL position (4), velocity (4)
        q = self.DeclareDiscreteState(4)
        v = self.DeclareDiscreteState(4)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("wheel_position", q)
        self.DeclareStateOutputPort("wheel_velocity", v)

    def quantise(self, angle: np.ndarray) -> np.ndarray:
        return np.floor(angle / self._count) * self._count

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        measured = self.quantise(self._x.Eval(context)[self._q_index])
        state.set_value(0, np.concatenate([measured, np.zeros(4)]))
        state.set_value(1, measured)
        state.set_value(2, np.zeros(4))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        measured = self.quantise(self._x.Eval(context)[self._q_index])
        pll = context.get_discrete_state(0).get_value()
        pos, vel = pll_step(pll[:4], pll[4:], measured, self._bandwidth, self._dt)
        state.set_value(0, np.concatenate([pos, vel]))
        state.set_value(1, measured)
        state.set_value(2, vel)
