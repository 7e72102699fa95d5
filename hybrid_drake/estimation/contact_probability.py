"""Phase-based contact probability (thesis 4.3.1, Eq. 4.8 and 4.9, after Bledt et al. [20]).

Each leg follows a planned contact state s_phi (1 = contact, 0 = swing) and a phase
phi = (t - t_start) / T in [0, 1] through its current contact or swing sub-phase (Eq. 4.8; the
controllers publish it in the contact schedule). The probability that the leg is really in contact
is high mid-stance and low mid-swing, and uncertain near the planned switches (Figure 4.4). The
estimator turns it into the noise gain xi of Eq. 4.15.
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.config.estimator_config import ContactProbabilityParams
from hybrid_drake.model.jit import kernel
from hybrid_drake.model.robot_interface import CONTACT_SCHEDULE_SIZE

# Layout of `pack_params`: the mu / sigma of Eq. 4.9 as one float64 array for the kernels.
PARAM_ORDER = ("mu_c0", "sigma_c0", "mu_c1", "sigma_c1", "mu_s0", "sigma_s0", "mu_s1", "sigma_s1")
MU_C0, SIGMA_C0, MU_C1, SIGMA_C1, MU_S0, SIGMA_S0, MU_S1, SIGMA_S1 = range(len(PARAM_ORDER))
N_PARAMS = len(PARAM_ORDER)
# The contact_schedule port (model/robot_interface.py): s_phi per leg, then the phase per leg.
S_PLANNED, S_PHASE = 0, CONTACT_SCHEDULE_SIZE // 2


def pack_params(params: ContactProbabilityParams) -> np.ndarray:
    """The parameters in PARAM_ORDER (packed once by the estimator, never per tick)."""
    return np.array([float(getattr(params, name)) for name in PARAM_ORDER])


@kernel
def contact_probability_leg(s_phi: float, phase: float, p: np.ndarray) -> float:
    """P(c | s_phi, phi) of one leg (Eq. 4.9), clipped to [0, 1]; p: `pack_params`.

    Contact (s_phi >= 0.5): (erf((phi - mu_c0) / (sqrt2 sigma_c0)) + erf((mu_c1 - phi) / (sqrt2 sigma_c1))) / 2;
    swing: (2 + erf((mu_s0 - phi) / (sqrt2 sigma_s0)) + erf((phi - mu_s1) / (sqrt2 sigma_s1))) / 2."""
    k = 1.0 / math.sqrt(2.0)
    if s_phi >= 0.5:
        v = math.erf((phase - p[MU_C0]) * k / p[SIGMA_C0]) + math.erf((p[MU_C1] - phase) * k / p[SIGMA_C1])
    else:
        v = 2.0 + math.erf((p[MU_S0] - phase) * k / p[SIGMA_S0]) + math.erf((phase - p[MU_S1]) * k / p[SIGMA_S1])
    return min(1.0, max(0.0, 0.5 * v))


@kernel
def noise_gains(schedule: np.ndarray, p: np.ndarray, kappa: float) -> np.ndarray:
    """xi per leg: 1 + kappa (1 - P(c | s_phi, phi)) (Eq. 4.15, the diagonal of Eq. 4.14).

    schedule: the contact_schedule port, s_phi per leg then the phase; a negative phase means
    P = s_phi clipped to [0, 1], a non-finite entry P = 1 (trust the leg as if no schedule were known)."""
    xi = np.empty(S_PHASE)
    for i in range(S_PHASE):
        s, phase = schedule[S_PLANNED + i], schedule[S_PHASE + i]
        if not (math.isfinite(s) and math.isfinite(phase)):
            prob = 1.0
        elif phase < 0.0:
            prob = min(1.0, max(0.0, s))
        else:
            prob = contact_probability_leg(s, phase, p)
        xi[i] = 1.0 + kappa * (1.0 - prob)
    return xi
