"""Phase-based contact probability (Eq. 4.8, 4.9) reproduces the shape of Figure 4.4."""

from __future__ import annotations

import math
import unittest

import numpy as np

from hybrid_drake.estimation.contact_probability import (
    ContactProbabilityParams,
    contact_probability,
    contact_probability_scalar,
    subphase,
)

PARAMS = ContactProbabilityParams()


class Figure44Test(unittest.TestCase):
    phases = np.linspace(0.0, 1.0, 201)

    def test_mid_stance_near_one_and_mid_swing_near_zero(self):
        self.assertGreater(contact_probability(np.array(1.0), np.array(0.5)), 0.999)
        self.assertLess(contact_probability(np.array(0.0), np.array(0.5)), 1e-3)

    def test_low_at_stance_ends_high_at_swing_ends(self):
        stance = contact_probability(np.ones_like(self.phases), self.phases)
        swing = contact_probability(np.zeros_like(self.phases), self.phases)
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
        wide = ContactProbabilityParams(sigma_c0=0.15, sigma_c1=0.15, sigma_s0=0.15, sigma_s1=0.15)
        phi = np.array(0.15)
        self.assertLess(contact_probability(np.array(1.0), phi, wide), contact_probability(np.array(1.0), phi))

    def test_matches_scipy_erf_and_scalar_path(self):
        rng = np.random.default_rng(0)
        s = rng.integers(0, 2, 50).astype(float)
        phi = rng.uniform(0, 1, 50)
        p = PARAMS
        c = 1 / math.sqrt(2)
        erf = np.vectorize(math.erf)  # independent of the module's scipy erf
        ref = 0.5 * (s * (erf((phi - p.mu_c0) * c / p.sigma_c0) + erf((p.mu_c1 - phi) * c / p.sigma_c1))
                     + (1 - s) * (2 + erf((p.mu_s0 - phi) * c / p.sigma_s0) + erf((phi - p.mu_s1) * c / p.sigma_s1)))
        np.testing.assert_allclose(contact_probability(s, phi), ref, atol=1e-12)
        scalar = [contact_probability_scalar(a, b) for a, b in zip(s, phi, strict=True)]
        np.testing.assert_allclose(scalar, ref, atol=1e-12)

    def test_within_unit_interval(self):
        phi = np.linspace(-0.5, 1.5, 41)
        for s in (0.0, 1.0):
            p = contact_probability(np.full_like(phi, s), phi)
            self.assertTrue(np.all((p >= 0) & (p <= 1)))


class SubphaseTest(unittest.TestCase):
    def test_linear_in_time_and_clipped(self):
        np.testing.assert_allclose(subphase(1.25, 1.0, 0.5), 0.5)
        np.testing.assert_allclose(subphase(np.array([0.9, 1.0, 1.5, 2.0]), 1.0, 0.5), [0.0, 0.0, 1.0, 1.0])
        self.assertTrue(np.isfinite(subphase(1.0, 1.0, 0.0)))


if __name__ == "__main__":
    unittest.main()
