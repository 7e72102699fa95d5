"""Phase-based contact probability (thesis 4.3.1, Eq. 4.8 and 4.9, after Bledt et al. [20]).

Each leg follows a planned contact state s_phi (1 = contact, 0 = swing) and a phase in
[0, 1) through its current contact or swing sub-phase. The probability that the leg is
really in contact is high mid-stance and low mid-swing, and uncertain near the planned
switches (Figure 4.4). The estimator turns it into the noise gain xi of Eq. 4.15.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erf as _erf

from hybrid_drake.config.estimator_config import ContactProbabilityParams

DEFAULT_PARAMS = ContactProbabilityParams()


def subphase(t: float | np.ndarray, t_start: float | np.ndarray, duration: float | np.ndarray) -> np.ndarray:
    """Phase through a contact or swing sub-phase, phi = (t - t_start) / T, clipped to [0, 1] (Eq. 4.8)."""
    duration = np.maximum(np.asarray(duration, dtype=float), 1e-9)
    return np.clip((np.asarray(t, dtype=float) - t_start) / duration, 0.0, 1.0)


def contact_probability(s_phi: np.ndarray, phase: np.ndarray,
                        params: ContactProbabilityParams = DEFAULT_PARAMS) -> np.ndarray:
    """P(c | s_phi, phi) per leg (Eq. 4.9).

    s_phi: planned contact state per leg (1 contact, 0 swing); phase: progress through the
    current sub-phase, in [0, 1]. Returns probabilities in [0, 1], same shape.
    """
    s = np.asarray(s_phi, dtype=float)
    phi = np.asarray(phase, dtype=float)
    p = params
    k = 1.0 / math.sqrt(2.0)
    stance = _erf((phi - p.mu_c0) * (k / p.sigma_c0)) + _erf((p.mu_c1 - phi) * (k / p.sigma_c1))
    swing = 2.0 + _erf((p.mu_s0 - phi) * (k / p.sigma_s0)) + _erf((phi - p.mu_s1) * (k / p.sigma_s1))
    return np.clip(0.5 * (s * stance + (1.0 - s) * swing), 0.0, 1.0)


def contact_probability_scalar(s_phi: float, phase: float,
                               params: ContactProbabilityParams = DEFAULT_PARAMS) -> float:
    """Eq. 4.9 for one leg on plain floats (the estimator's per-tick path, no numpy overhead)."""
    p = params
    k = 1.0 / math.sqrt(2.0)
    if s_phi >= 0.5:
        v = math.erf((phase - p.mu_c0) * k / p.sigma_c0) + math.erf((p.mu_c1 - phase) * k / p.sigma_c1)
    else:
        v = 2.0 + math.erf((p.mu_s0 - phase) * k / p.sigma_s0) + math.erf((phase - p.mu_s1) * k / p.sigma_s1)
    return min(1.0, max(0.0, 0.5 * v))
