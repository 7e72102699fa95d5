"""The wheel loop (ODrive velocity mode: D gain, integrator, damping feed-forward), the one
rolling radius, the controller.wheel config section and the speed-error metric."""

from __future__ import annotations

import math
import unittest
import xml.etree.ElementTree as ET

import numpy as np

from hybrid_drake.app.metrics import SPEED_SETTLE_S, speed_error_pct
from hybrid_drake.config.controller_config import ControllerConfig, StandHoldConfig, WheelConfig
from hybrid_drake.config.typed_yaml import ConfigError, load_typed
from hybrid_drake.control.stand_hold import SAMPLE_SIZE, SAMPLE_WHEEL_Q, StandHold, hold_tick
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.contact_velocity import rolling_radius
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")


class IntegratorTest(unittest.TestCase):
    """Stand/hold's wheel integrator (`hold_tick`) on the rates its command sends while holding."""

    def setUp(self):
        self.hold = StandHold(ROBOT, StandHoldConfig(), 500.0, WheelConfig())
        cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
        cmd.v_drive_x, cmd.v_yaw = 1.0, 0.5
        self.cmd = cmd[:]
        self.ramp = self.hold.start_ramp(0.0, np.tile(ROBOT.params.rest_pose, 4), self.cmd)
        self.rate = self.hold.targets(5.0, self.ramp, self.cmd)[0][16 + 3::4]  # the desired wheel rates sent

    def run_ticks(self, n: int, measured, sample: np.ndarray | None = None, holding: bool = True) -> np.ndarray:
        sample = np.zeros(SAMPLE_SIZE) if sample is None else sample
        for k in range(n):
            sample = hold_tick(holding, 5.0 + k * 0.002, self.ramp, self.cmd, self.hold._tick_consts, sample,
                               np.asarray(measured(k), dtype=float))
        return sample

    def test_integrates_the_desired_rate(self):
        self.assertTrue(np.all(self.rate != 0.0) and self.rate[0] != self.rate[1])  # turning: right != left
        sample = self.run_ticks(100, lambda k: self.rate * (k + 1) * 0.002)  # the wheels follow exactly
        np.testing.assert_allclose(sample[SAMPLE_WHEEL_Q:], self.rate * 0.2, rtol=1e-12)
        sample = self.run_ticks(10, lambda k: np.zeros(4), holding=False)  # standing up: the wheels held
        np.testing.assert_array_equal(sample[SAMPLE_WHEEL_Q:], 0.0)

    def test_anti_windup_holds_within_the_limit_of_the_measured_angle(self):
        limit = WheelConfig().integrator_limit
        sample = self.run_ticks(1000, lambda k: np.zeros(4))  # blocked wheels: the integral would grow far
        np.testing.assert_allclose(sample[SAMPLE_WHEEL_Q:], np.sign(self.rate) * limit, rtol=1e-12)
        sample = self.run_ticks(1, lambda k: [np.nan, 0.0, 0.0, 0.0], sample)
        self.assertTrue(np.all(np.isfinite(sample)))
        self.assertEqual(sample[SAMPLE_WHEEL_Q], np.sign(self.rate[0]) * limit + self.rate[0] * 0.002)


class FeedForwardAndRadiusTest(unittest.TestCase):
    def test_wheel_feedforward_is_the_urdf_damping_times_the_desired_rate(self):
        root = ET.parse(ROBOT.urdf_path).getroot()
        damping = {j.get("name"): float(j.find("dynamics").get("damping")) for j in root.iter("joint")
                   if j.find("dynamics") is not None}
        hold = StandHold(ROBOT, StandHoldConfig(), 500.0, WheelConfig())
        cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
        cmd.v_drive_x = 2.0
        ramp = hold.start_ramp(0.0, np.tile(ROBOT.params.rest_pose, 4), cmd[:])
        desired, tau = hold.targets(5.0, ramp, cmd[:])
        v_wheel = desired[16 + 3::4]
        expected = np.array([damping[n] for n in ROBOT.wheel_joint_names]) * v_wheel
        np.testing.assert_allclose(tau[3::4], expected, rtol=1e-12)
        off = StandHold(ROBOT, StandHoldConfig(), 500.0, WheelConfig(feedforward=False))
        self.assertTrue(np.all(off.targets(5.0, ramp, cmd[:])[1][3::4] == 0.0))
        # Ground speed from the wheel rate through the torus's rolling radius is the command.
        q1 = desired[:16:4]
        np.testing.assert_allclose(-v_wheel * rolling_radius(ROBOT.leg_geometry, q1, 0.0), 2.0, rtol=1e-12)

    def test_rolling_radius_is_the_distance_from_axle_to_the_lowest_tire_point(self):
        g = ROBOT.leg_geometry
        for tilt in np.linspace(-0.8, 0.8, 9):
            axis = np.array([0.0, math.cos(tilt), math.sin(tilt)])  # wheel axle tilted by the abad angle
            down = np.array([0.0, 0.0, -1.0])
            u = down - down.dot(axis) * axis
            offset = g.r * u / np.linalg.norm(u) + g.b_end * down  # centre -> lowest point of the torus
            lever = np.linalg.norm(offset - offset.dot(axis) * axis)
            self.assertAlmostEqual(float(rolling_radius(g, np.array([tilt]), 0.0)[0]), lever, places=12)


class WheelConfigTest(unittest.TestCase):
    def test_defaults_load_and_bad_values_are_rejected(self):
        self.assertEqual(WheelConfig().check(), [])
        for key, bad in (("ki", float("nan")), ("ki", -1.0), ("integrator_limit", float("nan")),
                         ("integrator_limit", 0.01), ("integrator_limit", float("inf"))):
            with self.assertRaises(ConfigError, msg=(key, bad)) as err:
                load_typed(ControllerConfig, {"wheel": {key: bad}}, "controller.yaml")
            self.assertIn(key, str(err.exception))


class SpeedErrorTest(unittest.TestCase):
    def test_mean_forward_speed_after_the_command_settles(self):
        t = np.arange(0.0, 6.0, 0.002)
        user = np.where(t >= 1.5, 2.0, 0.0)
        filtered = np.clip((t - 1.5) * 2.0, 0.0, 2.0)  # reaches 2 m/s at t = 2.5 s
        yaw = 0.3  # heading: the forward speed is along it
        speed = np.where(t >= 2.5 + SPEED_SETTLE_S, 1.97, 0.5)  # slow before the window: must not count
        quat = np.tile([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], (len(t), 1))
        q = np.concatenate([quat, np.zeros((len(t), 3))], axis=1)
        v = np.zeros((len(t), 6))
        v[:, 3], v[:, 4] = speed * math.cos(yaw), speed * math.sin(yaw)
        v[:, 3] += -0.1 * math.sin(yaw)  # a sideways drift, not forward speed
        v[:, 4] += 0.1 * math.cos(yaw)
        self.assertAlmostEqual(speed_error_pct(t, q, v, user, filtered), -1.5, places=9)
        self.assertIsNone(speed_error_pct(t, q, v, np.zeros_like(t), np.zeros_like(t)))


if __name__ == "__main__":
    unittest.main()
