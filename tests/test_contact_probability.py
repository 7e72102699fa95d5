"""Phase-based contact probability (Eq. 4.9) at phases where it has a closed form, and the shape of
Figure 4.4. Each erf of Eq. 4.9 is a normal CDF: Phi(x) = (1 + erf(x / sqrt 2)) / 2; one sigma
past the expected touch-down, with the lift-off many sigmas away, a stance leg is in contact with
probability Phi(1). scipy's normal CDF is the reference."""

from __future__ import annotations

import unittest

import numpy as np
from scipy.stats import norm

from hybrid_drake.config.estimator_config import ContactProbabilityParams
from hybrid_drake.estimation.contact_probability import (
    MU_C0,
    PARAM_ORDER,
    SIGMA_S1,
    contact_probability_leg,
    pack_params,
)

PARAMS = ContactProbabilityParams()  # mu 0.05 / 0.95, sigma 0.05: the far switch is 18 sigmas away
P = pack_params(PARAMS)


def prob(s_phi: float, phase: float, params: np.ndarray = P) -> float:
    return contact_probability_leg(s_phi, phase, params)


class ClosedFormTest(unittest.TestCase):
    def test_packed_in_param_order(self):
        self.assertEqual((PARAM_ORDER[MU_C0], PARAM_ORDER[SIGMA_S1]), ("mu_c0", "sigma_s1"))
        np.testing.assert_array_equal(P, [getattr(PARAMS, name) for name in PARAM_ORDER])

    def test_stance_is_the_normal_cdf_of_the_sigmas_past_touch_down(self):
        mu, sigma = PARAMS.mu_c0, PARAMS.sigma_c0
        for k in (-2.0, -1.0, 0.0, 0.5, 1.0, 2.0, 3.0):
            self.assertAlmostEqual(prob(1.0, mu + k * sigma), norm.cdf(k), places=14)
        self.assertEqual(prob(1.0, mu), 0.5)

    def test_stance_before_lift_off_and_swing_around_its_switches(self):
        p = PARAMS
        for k in (-1.0, 0.0, 1.0, 2.0):
            self.assertAlmostEqual(prob(1.0, p.mu_c1 - k * p.sigma_c1), norm.cdf(k), places=14)
            # Swing: in contact until the lift-off (1 - Phi), again after the touch-down (Phi).
            self.assertAlmostEqual(prob(0.0, p.mu_s0 + k * p.sigma_s0), 1.0 - norm.cdf(k), places=14)
            self.assertAlmostEqual(prob(0.0, p.mu_s1 + k * p.sigma_s1), norm.cdf(k), places=14)

    def test_other_parameters(self):
        params = ContactProbabilityParams(mu_c0=0.2, sigma_c0=0.1, mu_c1=0.9, sigma_c1=0.02)
        self.assertAlmostEqual(prob(1.0, 0.0, pack_params(params)), norm.cdf(-2.0), places=14)
        self.assertAlmostEqual(prob(1.0, 0.88, pack_params(params)), norm.cdf(1.0), places=10)  # 6.8 sigmas past mu_c0

    def test_mid_stance_one_mid_swing_zero(self):
        self.assertAlmostEqual(prob(1.0, 0.5), 1.0, places=15)
        self.assertAlmostEqual(prob(0.0, 0.5), 0.0, places=15)


class Figure44Test(unittest.TestCase):
    phases = np.linspace(0.0, 1.0, 201)

    def test_low_at_stance_ends_high_at_swing_ends(self):
        stance = np.array([prob(1.0, phi) for phi in self.phases])
        swing = np.array([prob(0.0, phi) for phi in self.phases])
        self.assertLess(stance[0], 0.2)
        self.assertLess(stance[-1], 0.2)
        self.assertGreater(swing[0], 0.8)
        self.assertGreater(swing[-1], 0.8)
        # Stance: rises then falls; swing: falls then rises (Figure 4.4).
        mid = len(self.phases) // 2
        self.assertTrue(np.all(np.diff(stance[:mid]) >= -1e-12))
        self.assertTrue(np.all(np.diff(stance[mid:]) <= 1e-12))
        self.assertTrue(np.all(np.diff(swing[:mid]) <= 1e-12))
        self.assertTrue(np.all(np.diff(swing[mid:]) >= -1e-12))

    def test_larger_sigma_spreads_the_transition(self):
        wide = pack_params(ContactProbabilityParams(sigma_c0=0.15, sigma_c1=0.15, sigma_s0=0.15, sigma_s1=0.15))
        self.assertLess(prob(1.0, 0.15, wide), prob(1.0, 0.15))

    def test_within_unit_interval(self):
        for s in (0.0, 1.0):
            p = np.array([prob(s, phi) for phi in np.linspace(-0.5, 1.5, 41)])
            self.assertTrue(np.all((p >= 0) & (p <= 1)))


if __name__ == "__main__":
    unittest.main()
