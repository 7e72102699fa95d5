"""RobotHardware's safety arithmetic (hardware/robot/safety_kernels.py), the one implementation of each
limit, checked by what it must guarantee: every command it passes lies within the joint limits and
near the measured leg positions, a command within them passes unchanged, no non-finite value ever
passes; worked examples of the clamps and their count; the watchdog and the measured limits flag
exactly the drives and joints beyond their bounds, at the bounds' edges; and the words for each."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config
from hybrid_drake.hardware.robot import safety
from hybrid_drake.hardware.robot import safety_kernels as sk
from hybrid_drake.hardware.robot.drives import Drives
from hybrid_drake.model.robot_model import RobotModel

CFG = load_hardware_config(bundled_config_path())
ROBOT = RobotModel.load(CFG.robot)
LIM = safety.JointLimits.from_config(CFG, ROBOT)
LO, HI = LIM.command_bounds
WHEEL = Drives(CFG, LIM.v_max, LIM.tau_max).is_wheel
LEGS, WHEELS = np.flatnonzero(~WHEEL), np.flatnonzero(WHEEL)
E = CFG.safety.max_position_error
LEG = np.isfinite(LIM.q_lower)  # the wheels have no position limits
MID = np.where(LEG, 0.5 * (np.where(LEG, LIM.q_lower, 0.0) + np.where(LEG, LIM.q_upper, 0.0)), 0.0)
HALF_RANGE = np.where(LEG, 0.5 * (np.where(LEG, LIM.q_upper, 0.0) - np.where(LEG, LIM.q_lower, 0.0)), 10.0)
NAMES = list(LIM.names) + ["imu"]


def limited(desired, ff, gains, q_meas, max_error: float = E):
    """(code or count, out (5, 16)) of limited_command; gains None: the config's."""
    out = np.full((5, 16), -7.0)
    n = sk.limited_command(desired, ff, gains if gains is not None else np.zeros(32), gains is not None, q_meas,
                           WHEEL.astype(float), max_error, LIM.kp, LIM.kd, LO, HI, out)
    return n, out


def as_sent(desired, ff, gains) -> np.ndarray:
    """The command before any clamp (5, 16): the behaviour's gains with the wheels' kp 0, or the config's."""
    kp, kd = (np.where(WHEEL, 0.0, gains[:16]), gains[16:]) if gains is not None else (LIM.kp, LIM.kd)
    return np.array([desired[:16], desired[16:], ff, kp, kd])


def commands(rng, k: int):
    """Commands across and beyond the limits: every field clamped in some, none in others."""
    for i in range(k):
        s = 0.0 if i % 4 == 0 else 1.5  # a quarter well inside every limit
        q_meas = MID + rng.normal(0, 0.3, 16)
        desired = np.concatenate([q_meas + rng.normal(0, s * E, 16), rng.normal(0, s * LIM.v_max)])
        ff = rng.normal(0, s * LIM.tau_max)
        gains = np.concatenate([rng.uniform(0, (1 + s) * LIM.kp), rng.uniform(0, (1 + s) * LIM.kd)])
        yield desired, ff, None if i % 3 == 0 else gains, q_meas


class LimitedCommandTest(unittest.TestCase):
    def test_every_command_is_within_the_limits_and_near_the_measured_legs(self):
        clamped = 0
        for desired, ff, gains, q_meas in commands(np.random.default_rng(4), 400):
            n, out = limited(desired, ff, gains, q_meas)
            self.assertGreaterEqual(n, 0)
            self.assertTrue(np.all((LO <= out) & (out <= HI)))
            feasible = LEG & (LIM.q_lower <= q_meas) & (q_meas <= LIM.q_upper)
            self.assertTrue(np.all(np.abs(out[sk.Q] - q_meas)[feasible] <= E * (1 + 1e-12)))
            raw = as_sent(desired, ff, gains)
            # Unchanged where the value was within its bounds (and, a leg's position, near its measurement).
            keep = (LO <= raw) & (raw <= HI)
            keep[sk.Q] &= ~LEG | (np.abs(raw[sk.Q] - q_meas) <= E)
            np.testing.assert_array_equal(out[keep], raw[keep])
            # The count: each value changed, a leg's position twice when both clamps moved it.
            changed = int(np.count_nonzero(out != raw))
            self.assertTrue(changed <= n <= changed + len(LEGS), (n, changed))
            self.assertEqual(n == 0, changed == 0)
            clamped += n > 0
        self.assertGreater(clamped, 200)  # the clamps were exercised
        self.assertLess(clamped, 400)  # and some commands passed untouched

    def test_a_command_within_every_limit_passes_unchanged(self):
        rng = np.random.default_rng(7)
        q_meas = MID + rng.uniform(-0.5, 0.5, 16) * HALF_RANGE
        desired = np.concatenate([q_meas + rng.uniform(-E, E, 16), rng.uniform(-1, 1, 16) * LIM.v_max])
        ff, gains = rng.uniform(-1, 1, 16) * LIM.tau_max, np.concatenate([0.9 * LIM.kp, 0.9 * LIM.kd])
        for g in (gains, None):
            n, out = limited(desired, ff, g, q_meas)
            self.assertEqual(n, 0)
            np.testing.assert_array_equal(out, as_sent(desired, ff, g))

    def test_worked_clamps_and_their_count(self):
        """No tracking clamp (max_error inf): the FR knee above its upper limit and the three other
        knees at 0, below their lower limit (4), a leg velocity (1), a wheel torque (1), a kp (1)."""
        desired, ff = np.zeros(32), np.zeros(16)
        desired[2], desired[16 + 1], ff[3] = 5.0, 1000.0, -50.0
        gains = np.concatenate([LIM.kp, LIM.kd])
        gains[5] = 1e4
        self.assertTrue(np.all(LIM.q_lower[[2, 6, 10, 14]] > 0.0) and 5.0 > LIM.q_upper[2])
        n, out = limited(desired, ff, gains, desired[:16].copy(), max_error=np.inf)
        self.assertEqual(n, 4 + 1 + 1 + 1)
        self.assertEqual(out[sk.Q, 2], LIM.q_upper[2])
        self.assertEqual(out[sk.Q, 6], LIM.q_lower[6])
        self.assertEqual(out[sk.Q, 0], 0.0)
        self.assertEqual(out[sk.V, 1], LIM.v_max[1])
        self.assertEqual(out[sk.TAU, 3], -LIM.tau_max[3])
        self.assertEqual(out[sk.KP, 5], LIM.kp[5])
        self.assertTrue(np.all(out[sk.KP, WHEELS] == 0.0))  # the wheels run in velocity mode
        # The tracking clamp: a leg asked 2 E away from where it is goes E toward it (counted once).
        q_meas = MID.copy()
        desired[:16], desired[16:], ff = MID, 0.0, np.zeros(16)
        desired[LEGS[0]] += 2 * E
        n, out = limited(desired, ff, None, q_meas)
        self.assertEqual(n, 1)
        self.assertEqual(out[sk.Q, LEGS[0]], MID[LEGS[0]] + E)

    def test_no_non_finite_value_ever_passes(self):
        desired, ff, _, q_meas = next(commands(np.random.default_rng(5), 1))
        gains = np.concatenate([LIM.kp, LIM.kd])
        leg = int(LEGS[0])
        cases = (("desired", 3, sk.Q, 3), ("desired", 20, sk.V, 4), ("ff", 7, sk.TAU, 7), ("gains", leg, sk.KP, leg),
                 ("gains", 30, sk.KD, 14))
        for where, i, row, joint in cases:
            for bad in (np.nan, np.inf, -np.inf):
                args = {"desired": desired.copy(), "ff": ff.copy(), "gains": gains.copy(), "q_meas": q_meas.copy()}
                args[where][i] = bad
                n, mask = limited(**args)
                self.assertEqual(n, sk.NOT_FINITE, (where, i, bad))
                want = np.zeros((5, 16))
                want[row, joint] = 1.0
                np.testing.assert_array_equal(mask, want)  # exactly the value that is not finite
        # A leg's measured position not finite: no command can track it.
        q = q_meas.copy()
        q[leg] = np.nan
        self.assertEqual(limited(desired, ff, gains, q)[0], sk.MEASUREMENT_NOT_FINITE)
        # What the command does not use is no reason to refuse it: a wheel's measured position
        # (velocity mode) and a wheel's kp (sent as 0).
        q, g = q_meas.copy(), gains.copy()
        q[WHEELS[0]], g[WHEELS[1]] = np.nan, np.nan
        n, out = limited(desired, ff, g, q)
        self.assertGreaterEqual(n, 0)
        self.assertTrue(np.isfinite(out).all())
        self.assertEqual(out[sk.KP, WHEELS[1]], 0.0)

    def test_the_non_finite_values_named(self):
        desired, ff = np.zeros(32), np.zeros(16)
        desired[2], desired[16 + 3], ff[15] = np.nan, np.inf, -np.inf
        n, mask = limited(desired, ff, None, np.zeros(16))
        self.assertEqual(n, sk.NOT_FINITE)
        self.assertEqual(safety.nonfinite_fields(LIM.names, mask, as_sent(desired, ff, None)),
                         ["FR_knee position=nan", "FR_wheel velocity=inf", "HL_wheel torque=-inf"])


class FaultFlagsTest(unittest.TestCase):
    def flags(self, t, heard, q, v):
        s = CFG.safety
        silent, outside = np.full(17, -1.0), np.full(16, -1.0)
        said = sk.fault_flags(t, heard, s.motor_timeout, s.imu_timeout, q, v, LIM.q_lower, LIM.q_upper,
                              s.position_margin, s.velocity_margin * LIM.v_max, silent, outside)
        self.assertEqual(said, bool(silent.any() or outside.any()))
        return said, silent, outside

    def test_silent_exactly_beyond_each_timeout(self):
        s, t = CFG.safety, 10.0
        heard = np.full(17, t - 0.001)
        self.assertFalse(self.flags(t, heard, MID, np.zeros(16))[0])
        heard[[2, 9]] = t - s.motor_timeout * (1 + 1e-6), t - s.motor_timeout * (1 - 1e-6)
        heard[4] = -np.inf  # never heard
        heard[16] = t - s.imu_timeout * (1 + 1e-6)
        said, silent, outside = self.flags(t, heard, MID, np.zeros(16))
        self.assertTrue(said)
        np.testing.assert_array_equal(np.flatnonzero(silent), [2, 4, 16])
        self.assertFalse(outside.any())
        self.assertEqual(safety.silent_names(NAMES, silent), [NAMES[2], NAMES[4], "imu"])

    def test_outside_exactly_beyond_each_limit_with_its_margin(self):
        s, t, heard = CFG.safety, 1.0, np.full(17, 0.999)
        m, leg = s.position_margin, int(LEGS[1])
        for q_i, v_i, want in ((LIM.q_upper[leg] + m + 1e-6, 0.0, sk.POSITION_OUTSIDE),
                               (LIM.q_upper[leg] + m - 1e-6, 0.0, sk.INSIDE),
                               (LIM.q_lower[leg] - m - 1e-6, 0.0, sk.POSITION_OUTSIDE),
                               (MID[leg], -s.velocity_margin * LIM.v_max[leg] * (1 + 1e-9), sk.SPEED_OUTSIDE),
                               (MID[leg], s.velocity_margin * LIM.v_max[leg] * (1 - 1e-9), sk.INSIDE),
                               (LIM.q_upper[leg] + 2 * m, 1e6, sk.POSITION_OUTSIDE),  # the position named first
                               (np.nan, np.nan, sk.INSIDE)):  # a NaN reading is no limit's (the filter's)
            q, v = MID.copy(), np.zeros(16)
            q[leg], v[leg] = q_i, v_i
            said, silent, outside = self.flags(t, heard, q, v)
            self.assertEqual(outside[leg], want, (q_i, v_i))
            self.assertEqual(said, want != sk.INSIDE)
            self.assertFalse(silent.any())
        q, v = MID.copy(), np.zeros(16)
        q[WHEELS[0]], v[WHEELS[0]] = 1e6, 1.01 * s.velocity_margin * LIM.v_max[WHEELS[0]]  # wheels: speed only
        np.testing.assert_array_equal(self.flags(t, heard, q, v)[2], np.where(np.arange(16) == WHEELS[0],
                                                                              sk.SPEED_OUTSIDE, sk.INSIDE))

    def test_the_causes_named(self):
        q, v = np.full(16, 0.5), np.zeros(16)
        q[1] = 3.0
        v[7] = -1e3
        said, _, outside = self.flags(1.0, np.full(17, 0.999), q, v)
        causes = safety.measured_limit_causes(LIM, outside, q, v, CFG.safety.velocity_margin)
        self.assertEqual(len(causes), 2)
        self.assertIn("FR_hip at 3.000 rad, outside [", causes[0])
        self.assertIn(f"{LIM.names[7]} at -1000.0 rad/s, above {CFG.safety.velocity_margin} x", causes[1])


if __name__ == "__main__":
    unittest.main()
