"""Synthetic sensor signals for the estimator's tests and benchmark, from pinocchio's kinematics.

A level robot drives along its heading at a given speed profile while its body height may
oscillate. Each tick the legs put every tire's lowest point on the ground (inverse kinematics
of Eq. 4.4, checked by pinocchio), and each wheel's rate is solved from pinocchio's velocity of
the tire's material contact point so that it does not slip. The IMU reads pinocchio's frame
orientation, the body rate and the specific force; wheel angles are quantised like the Hall
encoders. Nothing here uses the estimator's own contact-velocity formulas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_drake.estimation.kalman import SensorSample
from hybrid_drake.model import kinematics as kin
from hybrid_drake.model.robot_model import RobotModel

G = 9.81


@dataclass
class SyntheticRun:
    t: np.ndarray  # (n,) s
    samples: list[SensorSample]
    position: np.ndarray  # (n, 3) true body position in G
    velocity: np.ndarray  # (n, 3) true body velocity in G
    max_slip: float  # largest material contact-point speed left after solving the wheel rates, m/s


def drive_straight(robot: RobotModel, speed: float = 2.0, duration: float = 5.0, rate_hz: float = 500.0,
                   ramp_s: float = 1.0, height: float = 0.30, height_amplitude: float = 0.0,
                   height_period_s: float = 2.0, yaw: float = 0.0, seed: int = 0,
                   gyro_noise: float = 0.002, accel_noise: float = 0.02, joint_velocity_noise: float = 0.01,
                   wheel_velocity_noise: float = 0.2) -> SyntheticRun:
    """Accelerate to `speed` over `ramp_s` (smooth), then hold it; body level at heading `yaw`."""
    rng = np.random.default_rng(seed)
    geom, m = robot.leg_geometry, robot.pin_model
    d = m.createData()
    dt = 1.0 / rate_hz
    n = int(round(duration * rate_hz))
    t = np.arange(n) * dt
    # Speed s(t) = speed * smoothstep(t / ramp), distance by exact integral of the smoothstep.
    tau = np.clip(t / ramp_s, 0, 1)
    s = speed * (3 * tau**2 - 2 * tau**3)
    a = speed * (6 * tau - 6 * tau**2) / ramp_s
    dist = np.where(t < ramp_s, speed * ramp_s * (tau**3 - 0.5 * tau**4), speed * (t - 0.5 * ramp_s))
    w = 2 * np.pi / height_period_s
    z = height + height_amplitude * np.sin(w * t)
    zd = height_amplitude * w * np.cos(w * t)
    zdd = -height_amplitude * w * w * np.sin(w * t)
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    R = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
    quat_wxyz = pin.Quaternion(R).coeffs()[[3, 0, 1, 2]]
    pos = dist[:, None] * heading + np.column_stack([np.zeros(n), np.zeros(n), z])
    vel = s[:, None] * heading + np.column_stack([np.zeros(n), np.zeros(n), zd])
    acc = a[:, None] * heading + np.column_stack([np.zeros(n), np.zeros(n), zdd])

    def leg_angles(body_z: float) -> np.ndarray:
        target = np.column_stack([np.zeros(4), geom.l1, np.full(4, -body_z) - geom.hip_offsets[:, 2]])
        q, ok = kin.inverse_kinematics(geom, target)
        assert ok.all()
        return q

    idx_q = [m.joints[m.getJointId(nm)].idx_q for nm in robot.leg_joint_names]
    idx_v = [m.joints[m.getJointId(nm)].idx_v for nm in robot.leg_joint_names]
    wheel_ids = [m.getJointId(nm) for nm in robot.wheel_joint_names]
    wheel_v = [m.joints[j].idx_v for j in wheel_ids]
    wheel_angle = np.zeros(4)
    pulse = 2 * np.pi / robot.params.hall_pulses_per_rev
    samples, max_slip = [], 0.0
    for k in range(n):
        q = leg_angles(z[k])
        qd = (leg_angles(z[k] + 1e-5 * zd[k]) - leg_angles(z[k] - 1e-5 * zd[k])) / 2e-5 if zd[k] else np.zeros((4, 3))
        qq = pin.neutral(m)
        qq[0:3] = pos[k]
        qq[3:7] = pin.Quaternion(R).coeffs()
        qq[idx_q] = q.ravel()
        v = np.zeros(m.nv)
        v[0:3] = R.T @ vel[k]  # free-flyer linear velocity in B
        v[idx_v] = qd.ravel()
        rates = np.zeros(4)
        for i, jid in enumerate(wheel_ids):
            slip0 = _contact_point_velocity(m, d, qq, v, jid, geom)
            v1 = v.copy()
            v1[wheel_v[i]] = 1.0
            per_rate = _contact_point_velocity(m, d, qq, v1, jid, geom) - slip0
            rates[i] = -(slip0 @ per_rate) / (per_rate @ per_rate)
            max_slip = max(max_slip, float(np.linalg.norm(slip0 + rates[i] * per_rate)))
        wheel_angle = wheel_angle + rates * dt
        specific_force = R.T @ (acc[k] + np.array([0.0, 0.0, G]))
        samples.append(SensorSample(
            imu_orientation=quat_wxyz.copy(),
            imu_angular_velocity=rng.normal(0, gyro_noise, 3),
            imu_linear_acceleration=specific_force + rng.normal(0, accel_noise, 3),
            leg_joint_position=q.ravel().copy(),
            leg_joint_velocity=qd.ravel() + rng.normal(0, joint_velocity_noise, 12),
            wheel_position=np.floor(wheel_angle / pulse) * pulse,
            wheel_velocity=rates + rng.normal(0, wheel_velocity_noise, 4),
        ))
    return SyntheticRun(t, samples, pos, vel, max_slip)


def _contact_point_velocity(m, d, qq, v, jid, geom) -> np.ndarray:
    """World velocity of the tire's material point at its lowest point, pinocchio."""
    pin.forwardKinematics(m, d, qq, v)
    X = d.oMi[jid]
    axis = X.rotation[:, 1]
    down = np.array([0.0, 0.0, -1.0])
    u = down - axis * (axis @ down)
    p = X.translation + geom.r * u / np.linalg.norm(u) + geom.b_end * down
    vel = d.v[jid]
    return X.rotation @ (vel.linear + np.cross(vel.angular, X.rotation.T @ (p - X.translation)))
