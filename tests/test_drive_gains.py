"""The simulated drives' per-frame gains (sim/drive_gains.py) against the PD law they stand for."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.sim.drive_gains import DriveGains, rescale_desired, rescale_desired_into


class RescaleTest(unittest.TestCase):
    def test_plant_pd_on_the_rescaled_state_is_the_commanded_pd(self):
        rng = np.random.default_rng(11)
        n = 16
        Kp, Kd = rng.uniform(1, 80, n), rng.uniform(0.1, 3, n)
        kp, kd = rng.uniform(0, 80, n), rng.uniform(0, 3, n)
        q, v, q_d, v_d = (rng.normal(size=n) for _ in range(4))
        out = rescale_desired(np.concatenate([q_d, v_d]), np.concatenate([kp, kd]), q, v, Kp, Kd)
        tau_plant = Kp * (out[:n] - q) + Kd * (out[n:] - v)
        np.testing.assert_allclose(tau_plant, kp * (q_d - q) + kd * (v_d - v), atol=1e-12)

    def test_the_plants_own_gains_leave_the_command_alone(self):
        n = 4
        K = np.array([60.0, 60.0, 60.0, 4.0])
        D = np.array([1.5, 1.5, 1.5, 0.4])
        desired = np.arange(8, dtype=float)
        out = rescale_desired(desired, np.concatenate([K, D]), np.full(n, 0.3), np.full(n, -0.2), K, D)
        np.testing.assert_allclose(out, desired, atol=1e-12)

    def test_kernel_reads_the_state_and_gives_the_same_bits(self):
        """The LeafSystem's kernel (joints picked out of the plant's state) against the numpy form."""
        rng = np.random.default_rng(12)
        n, nx = 16, 73
        q_index, v_index = rng.permutation(nx)[:n], rng.permutation(nx)[:n]
        for _ in range(20):
            Kp, Kd = rng.uniform(1, 80, n), rng.uniform(0.1, 3, n)
            desired, gains, x = rng.normal(size=2 * n), rng.uniform(0, 80, 2 * n), rng.normal(size=nx)
            out = np.empty(2 * n)
            rescale_desired_into(desired, gains, x, q_index, v_index, Kp, Kd, out)
            np.testing.assert_array_equal(out, rescale_desired(desired, gains, x[q_index], x[v_index], Kp, Kd))

    def test_zero_plant_gain_is_refused(self):
        with self.assertRaises(ValueError):
            DriveGains(np.array([60.0, 0.0]), np.array([1.0, 1.0]), np.array([0, 1]), np.array([2, 3]), 4)


if __name__ == "__main__":
    unittest.main()
