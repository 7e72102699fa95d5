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
from hybrid_drake.model.jit import kernel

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


# Layout of `pack_params`: the mu / sigma of Eq. 4.9 as one float64 array for the kernels.
PARAM_ORDER = ("mu_c0", "sigma_c0", "mu_c1", "sigma_c1", "mu_s0", "sigma_s0", "mu_s1", "sigma_s1")


def pack_params(params: ContactProbabilityParams) -> np.ndarray:
    """The parameters in PARAM_ORDER (packed once by the estimator, never per tick)."""
    return np.array([float(getattr(params, name)) for name in PARAM_ORDER])


@kernel
def contact_probability_leg(s_phi: float, phase: float, p: np.ndarray) -> float:
    """Eq. 4.9 for one leg; p: `pack_params`. The planned state is contact from s_phi >= 0.5 on."""
    k = 1.0 / math.sqrt(2.0)
    if s_phi >= 0.5:
        v = math.erf((phase - p[0]) * k / p[1]) + math.erf((p[2] - phase) * k / p[3])
    else:
        v = 2.0 + math.erf((p[4] - phase) * k / p[5]) + math.erf((phase - p[6]) * k / p[7])
    return min(1.0, max(0.0, 0.5 * v))


@kernel
def noise_gains(schedule: np.ndarray, p: np.ndarray, kappa: float) -> np.ndarray:
    """xi per leg (4,): 1 + kappa (1 - P(c | s_phi, phi)) (Eq. 4.15, the diagonal of Eq. 4.14).

    schedule: s_phi (4) then the phase (4); a negative phase means P = s_phi clipped to [0, 1],
    a non-finite entry P = 1 (trust the leg as if no schedule were known)."""
    xi = np.empty(4)
    for i in range(4):
        s, phase = schedule[i], schedule[4 + i]
        if not (math.isfinite(s) and math.isfinite(phase)):
            prob = 1.0
        elif phase < 0.0:
            prob = min(1.0, max(0.0, s))
        else:
            prob = contact_probability_leg(s, phase, p)
        xi[i] = 1.0 + kappa * (1.0 - prob)
    return xi


def contact_probability_scalar(s_phi: float, phase: float,
                               params: ContactProbabilityParams = DEFAULT_PARAMS) -> float:
    """Eq. 4.9 for one leg on plain floats: `contact_probability_leg` from Python."""
    return contact_probability_leg(float(s_phi), float(phase), pack_params(params))
