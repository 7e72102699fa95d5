"""RobotHardware's compiled safety arithmetic (hardware/robot/safety_kernels.py) against safety.py's numpy
functions, the form the tick used before: the limited command value for value, and the early out
never silent where the watchdog or the measured limits would speak."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config
from hybrid_drake.hardware.robot import safety
from hybrid_drake.hardware.robot.drives import Drives
from hybrid_drake.hardware.robot.safety_kernels import NOT_FINITE, anything_wrong, limited_command
from hybrid_drake.model.robot_model import RobotModel

CFG = load_hardware_config(bundled_config_path())
ROBOT = RobotModel.load(CFG.robot)
LIM = safety.JointLimits.from_config(CFG, ROBOT)
WHEEL = Drives(CFG, LIM.v_max, LIM.tau_max).is_wheel
E = CFG.safety.max_position_error
LEG = np.isfinite(LIM.q_lower)  # the wheels have no position limits
MID = 0.5 * (np.where(LEG, LIM.q_lower, 0.0) + np.where(LEG, LIM.q_upper, 0.0))
HALF_RANGE = np.where(LEG, 0.5 * (np.where(LEG, LIM.q_upper, 0.0) - np.where(LEG, LIM.q_lower, 0.0)), 10.0)


def numpy_form(desired, ff, gains, q_meas):
    """RobotHardware._limited_command's numpy form: (command (5, 16), values changed) or None."""
    if safety.nonfinite_fields(LIM.names, desired, ff):
        return None
    if gains is not None:
        kp, kd = np.where(WHEEL, 0.0, gains[:16]), gains[16:]
        if not (np.isfinite(kp).all() and np.isfinite(kd).all()):
            return None
    else:
        kp, kd = LIM.kp, LIM.kd
    q_d = np.where(WHEEL, desired[:16], np.clip(desired[:16], q_meas - E, q_meas + E))
    n = int(np.count_nonzero(q_d != desired[:16]))
    cmd, m = safety.limit_command(LIM, q_d, desired[16:], ff, kp, kd)
    return np.array(cmd), n + m


def kernel_form(desired, ff, gains, q_meas):
    out = np.full((5, 16), np.nan)
    lo, hi = LIM.command_bounds
    n = limited_command(desired, ff, gains if gains is not None else np.zeros(32), gains is not None, q_meas,
                        WHEEL.astype(float), E, LIM.kp, LIM.kd, lo, hi, out)
    return None if n == NOT_FINITE else (out, n)


def commands(rng, k: int):
    """Commands across and beyond the limits: every field clamped in some, none in others."""
    for i in range(k):
        s = 0.0 if i % 4 == 0 else 1.5  # a quarter well inside every limit
        q_meas = MID + rng.normal(0, 0.3, 16)
        desired = np.concatenate([q_meas + rng.normal(0, s * E, 16), rng.normal(0, s * LIM.v_max)])
        ff = rng.normal(0, s * LIM.tau_max)
        gains = np.concatenate([rng.uniform(0, (1 + s) * LIM.kp), rng.uniform(0, (1 + s) * LIM.kd)])
        gains = None if i % 3 == 0 else gains
        yield desired, ff, gains, q_meas


class LimitedCommandTest(unittest.TestCase):
    def test_same_command_and_count_as_the_numpy_form(self):
        changed = 0
        for desired, ff, gains, q_meas in commands(np.random.default_rng(4), 400):
            want, got = numpy_form(desired, ff, gains, q_meas), kernel_form(desired, ff, gains, q_meas)
            np.testing.assert_array_equal(got[0], want[0])
            self.assertEqual(got[1], want[1])
            changed += got[1] > 0
        self.assertGreater(changed, 200)  # the clamps were exercised
        self.assertLess(changed, 400)  # and some commands passed untouched

    def test_any_non_finite_value_is_left_to_the_numpy_form(self):
        rng = np.random.default_rng(5)
        desired, ff, gains, q_meas = next(commands(rng, 1))
        gains = np.concatenate([LIM.kp, LIM.kd])
        leg = int(np.flatnonzero(~WHEEL)[0])
        for where, i in (("desired", 3), ("desired", 20), ("ff", 7), ("gains", 2), ("gains", 30), ("q_meas", leg)):
            for bad in (np.nan, np.inf, -np.inf):
                args = {"desired": desired.copy(), "ff": ff.copy(), "gains": gains.copy(), "q_meas": q_meas.copy()}
                args[where][i] = bad
                self.assertIsNone(kernel_form(**args), (where, i, bad))
        # A wheel's measured position is not used (velocity mode): not a reason to fall back.
        q = q_meas.copy()
        q[int(np.flatnonzero(WHEEL)[0])] = np.nan
        want = numpy_form(desired, ff, gains, q)
        np.testing.assert_array_equal(kernel_form(desired, ff, gains, q)[0], want[0])


class AnythingWrongTest(unittest.TestCase):
    def numpy_says(self, t, heard, q, v) -> bool:
        s = CFG.safety
        silent = safety.watchdog(t, heard[:-1], list(LIM.names), s.motor_timeout)
        return bool(silent or t - heard[-1] > s.imu_timeout
                    or safety.measured_limit_faults(LIM, q, v, s.position_margin, s.velocity_margin))

    def kernel_says(self, t, heard, q, v) -> bool:
        s = CFG.safety
        return anything_wrong(t, heard, s.motor_timeout, s.imu_timeout, q, v, LIM.q_lower, LIM.q_upper,
                              s.position_margin, s.velocity_margin * LIM.v_max)

    def test_it_speaks_exactly_when_the_watchdog_or_the_limits_would(self):
        rng = np.random.default_rng(6)
        q_mid, span = MID, HALF_RANGE
        said = 0
        for k in range(600):
            t = 1.0
            heard = t - rng.uniform(0, 0.021, 17)  # timeouts 20 ms: some silent
            if k % 2:
                heard[:] = t - 0.001
            q = q_mid + span * rng.uniform(-1.03, 1.03, 16)  # some beyond limit + margin
            v = LIM.v_max * rng.uniform(-1.3, 1.3, 16)
            if k % 3:
                q, v = q_mid + 0.5 * span * rng.uniform(-1, 1, 16), 0.5 * LIM.v_max * rng.uniform(-1, 1, 16)
            if k % 50 == 0:
                heard[rng.integers(17)] = -np.inf  # never heard
            want = self.numpy_says(t, heard, q, v)
            self.assertEqual(self.kernel_says(t, heard, q, v), want, k)
            said += want
        self.assertGreater(said, 100)
        self.assertLess(said, 500)

    def test_a_nan_measurement_defers_to_the_numpy_functions(self):
        heard, q, v = np.full(17, 0.999), np.zeros(16), np.zeros(16)
        q[:] = MID
        self.assertFalse(self.kernel_says(1.0, heard, q, v))
        q[0] = np.nan
        self.assertTrue(self.kernel_says(1.0, heard, q, v))


if __name__ == "__main__":
    unittest.main()
