"""The sensors a real robot has, each its own system, sampled at the estimator rate.

They read only what the sensor would see: the IMU reads Drake's accelerometer and
gyroscope (C++), the encoders read joint positions and velocities from the plant state.
Noise is seeded from the scenario and drawn from a counter in the Context, so a run is
reproducible and a Simulator can be re-initialised. The error figures are the scenario's
`sensors:` section (config/sensors_config.py), passed in by sim/plant.py add_sensors.
The per-tick arithmetic is kernels (hybrid_drake/model/jit.py) writing into the update's state; what is
left in Python is Drake's port reads (and, for the IMU, the pose's quaternion).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.sensors_config import ImuNoise, JointEncoderNoise
from hybrid_drake.model.constants import GRAVITY
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.sim.wheel_pll import pll_step

NOISE_TABLE = 4096  # samples of unit white noise per sensor channel, drawn once from the seed


def noise_table(seed: int, salt: int, channels: int) -> np.ndarray:
    """Unit Gaussian noise, (NOISE_TABLE, channels): constant configuration, indexed by the tick in
    the Context, so a run is reproducible and costs no RNG per tick."""
    return np.random.default_rng((seed, salt)).standard_normal((NOISE_TABLE, channels))


@kernel
def imu_sample(gyro: np.ndarray, accel: np.ndarray, bias: np.ndarray, noise: np.ndarray, row: int,
               gyro_out: np.ndarray, accel_out: np.ndarray) -> None:
    """Measured = true + bias + white noise (noise row `row` of the table; bias: gyro then accel)."""
    for i in range(3):
        gyro_out[i] = gyro[i] + bias[i] + noise[row, i]
        accel_out[i] = accel[i] + bias[3 + i] + noise[row, 3 + i]


@kernel
def joint_encoder_sample(x: np.ndarray, q_index: np.ndarray, v_index: np.ndarray, q_noise: np.ndarray,
                         v_noise: np.ndarray, row: int, resolution: float, q_out: np.ndarray,
                         v_out: np.ndarray) -> None:
    """q = x[q_index] (+ noise when q_noise has rows), floored to whole counts of `resolution` when it
    is > 0; v = x[v_index] + noise."""
    for i in range(q_index.shape[0]):
        q = x[q_index[i]]
        if q_noise.shape[0] > 0:
            q = q + q_noise[row, i]
        if resolution > 0.0:
            q = np.floor(q / resolution) * resolution
        q_out[i] = q
    for i in range(v_index.shape[0]):
        v_out[i] = x[v_index[i]] + v_noise[row, i]


@kernel
def quantise(angle: np.ndarray, count: float) -> np.ndarray:
    """Encoder angle: whole counts of `count` rad below the true angle."""
    return np.floor(angle / count) * count


@kernel
def wheel_encoder_sample(x: np.ndarray, q_index: np.ndarray, count: float, pll: np.ndarray, bandwidth: float,
                         dt: float, pll_out: np.ndarray, q_out: np.ndarray, v_out: np.ndarray) -> None:
    """Hall counts of x[q_index] and one step of the PLL on them (pll: position (4), velocity (4))."""
    n = q_index.shape[0]
    angle = np.empty(n)
    for i in range(n):
        angle[i] = x[q_index[i]]
    measured = quantise(angle, count)
    pos, vel = pll_step(pll[:n].copy(), pll[n:].copy(), measured, bandwidth, dt)
    pll_out[:n] = pos
    pll_out[n:] = vel
    q_out[:] = measured
    v_out[:] = vel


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
        self._bias = np.array(list(cfg.gyro_bias) + list(cfg.accel_bias), dtype=np.float64)
        warm_up((imu_sample, (np.zeros(3), np.zeros(3), self._bias, self._noise, 0, np.zeros(3), np.zeros(3))))
        self._pose = self.DeclareAbstractInputPort("X_WB", AbstractValue.Make(RigidTransform()))
        self._gyro = self.DeclareVectorInputPort("angular_velocity", 3)
        self._accel = self.DeclareVectorInputPort("linear_acceleration", 3)
        self._tick = self.DeclareDiscreteState(1)
        self._quat = self.DeclareDiscreteState(np.array([1.0, 0.0, 0.0, 0.0]))
        self._gyro_out = self.DeclareDiscreteState(3)
        self._accel_out = self.DeclareDiscreteState(np.array([0.0, 0.0, GRAVITY]))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)  # valid before the first tick
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("imu_orientation", self._quat)
        self.DeclareStateOutputPort("imu_angular_velocity", self._gyro_out)
        self.DeclareStateOutputPort("imu_linear_acceleration", self._accel_out)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        tick = state.get_mutable_value(self._tick)  # the update's state starts as the Context's
        row = int(tick[0]) % NOISE_TABLE
        tick[0] += 1.0
        state.set_value(self._quat, self._pose.Eval(context).rotation().ToQuaternion().wxyz())
        imu_sample(self._gyro.Eval(context), self._accel.Eval(context), self._bias, self._noise, row,
                   state.get_mutable_value(self._gyro_out), state.get_mutable_value(self._accel_out))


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
        self._q_index, self._v_index = np.asarray(q_index, dtype=np.int64), np.asarray(v_index, dtype=np.int64)
        # Own salts per channel kind, so enabling position noise leaves the velocity draws as they were.
        self._noise = noise_table(seed, 2, len(v_index)) * cfg.velocity_noise
        # No position noise: a table of no rows (the kernel then adds nothing).
        self._q_noise = (noise_table(seed, 3, len(q_index)) * cfg.position_noise if cfg.position_noise
                         else np.zeros((0, len(q_index))))
        self._resolution = float(cfg.position_resolution)
        warm_up((joint_encoder_sample, (np.zeros(nx), self._q_index, self._v_index, self._q_noise, self._noise, 0,
                                        self._resolution, np.zeros(len(q_index)), np.zeros(len(v_index)))))
        self._x = self.DeclareVectorInputPort("plant_state", nx)
        self._tick = self.DeclareDiscreteState(1)
        self._q = self.DeclareDiscreteState(len(q_index))
        self._v = self.DeclareDiscreteState(len(v_index))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("leg_joint_position", self._q)
        self.DeclareStateOutputPort("leg_joint_velocity", self._v)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        tick = state.get_mutable_value(self._tick)  # the update's state starts as the Context's
        row = int(tick[0]) % NOISE_TABLE
        tick[0] += 1.0
        joint_encoder_sample(self._x.Eval(context), self._q_index, self._v_index, self._q_noise, self._noise, row,
                             self._resolution, state.get_mutable_value(self._q), state.get_mutable_value(self._v))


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
        self._q_index = np.asarray(q_index, dtype=np.int64)
        self._count = 2.0 * np.pi / pulses_per_rev
        self._bandwidth, self._dt = float(pll_bandwidth), float(period)
        n = len(self._q_index)
        pll = np.zeros(2 * n)
        pll.flags.writeable = False  # as a Context's state reads
        warm_up((wheel_encoder_sample, (np.zeros(nx), self._q_index, self._count, pll, self._bandwidth,
                                        self._dt, np.zeros(2 * n), np.zeros(n), np.zeros(n))),
                (quantise, (np.zeros(n), self._count)))
        self._x = self.DeclareVectorInputPort("plant_state", nx)
        self._pll = self.DeclareDiscreteState(2 * n)  # PLL position (n), velocity (n)
        self._q = self.DeclareDiscreteState(n)
        self._v = self.DeclareDiscreteState(n)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("wheel_position", self._q)
        self.DeclareStateOutputPort("wheel_velocity", self._v)

    def quantise(self, angle: np.ndarray) -> np.ndarray:
        return quantise(np.ascontiguousarray(angle, dtype=np.float64), self._count)

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        measured = self.quantise(self._x.Eval(context)[self._q_index])
        state.set_value(self._pll, np.concatenate([measured, np.zeros(len(measured))]))  # at rest
        state.set_value(self._q, measured)
        state.set_value(self._v, np.zeros(len(measured)))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        pll = context.get_discrete_state(self._pll).get_value()  # read-only, as warmed up
        wheel_encoder_sample(self._x.Eval(context), self._q_index, self._count, pll, self._bandwidth, self._dt,
                             state.get_mutable_value(self._pll), state.get_mutable_value(self._q),
                             state.get_mutable_value(self._v))
