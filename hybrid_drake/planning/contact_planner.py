"""Contact trajectory of the driving-stepping behaviour (thesis 5.1.3, Figures 5.4 and 5.5).

The gait state is a plain vector (GAIT_STATE_SIZE): the global phase phi_g in [0, 1) of the
gait cycle, the per-leg offsets o_i and stance fractions d_i in use, and the cycle time T.
Leg i is at phase phi_i = (phi_g - o_i) mod 1 and in contact while phi_i < d_i.

Gait changes: phi_g is never reset (it only advances by dt / T), and o_i, d_i move towards the
new gait's values at bounded rates (PlannerConfig.offset_rate r_o, stance_rate r_d, in cycles
per cycle) instead of jumping. So every leg's phase is continuous, and it keeps moving forward:
d phi_i / dt = (1 - o_i') / T >= (1 - r_o) / T > 0. The sub-phases stay monotone too: for the
contact sub-phase phi_i / d_i the derivative has the sign of phi_i' d_i - phi_i d_i', for the swing
sub-phase (phi_i - d_i) / (1 - d_i) that of phi_i' (1 - d_i) - d_i' (1 - phi_i); both are positive
when |d_i'| <= phi_i', which r_d <= 1 - r_o guarantees. A swing is therefore never cut short
or run backwards by a gait change; it ends, and the next contact starts, as in any cycle (its
duration in seconds scaled by at most 1 / (1 -+ r_o) while an offset moves).
Stand (stance fraction 1, no swing) is the exception: its fraction is switched, not slewed, at a
moment that changes no contact state (advance_gait), so no leg makes a short swing on the way.

Dynamic character (Figure 5.5): d_g = 2 gait_character - 1 in [-1, 1] (scenario schema:
gait_character in [0, 1], default 0.5 = the gait table as it is). The stance fraction becomes
d = clip(d_table - d_g * character_stretch, stance_min, stance_max): negative d_g lengthens contact
(static trot-walk), positive d_g lengthens swing (dynamic trot-run). The cycle time T is kept, so
contact is stretched against swing. Walk and stand ignore d_g (Gait.dynamic is False).
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.config.locomotion_config import PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES
from hybrid_drake.planning.gaits import GAITS

GAIT_STATE_SIZE = 10  # phi_g, offsets (4), stance fractions (4), period
_ALWAYS = 1.0 - 1e-9  # a stance fraction at or above this never swings (stand)
_GAIT_LIST = [GAITS[name] for name in GAIT_NAMES]


def dynamic_character(gait_character: float) -> float:
    """d_g in [-1, 1] from the scenario's gait_character in [0, 1] (Figure 5.5; module docstring)."""
    return float(np.clip(2.0 * gait_character - 1.0, -1.0, 1.0))


def gait_target(cfg: PlannerConfig, gait_index: float, gait_character: float) -> np.ndarray:
    """Offsets, stance fractions and period the gait asks for: (o (4), d (4), T) as one vector of 9.

    The stance fractions are the table's, stretched by the dynamic character (Figure 5.5).
    An index outside the table falls back to stand (pure driving).
    """
    i = int(round(gait_index)) if np.isfinite(gait_index) else 0
    gait = _GAIT_LIST[i] if 0 <= i < len(_GAIT_LIST) else GAITS["stand"]
    d = np.array(gait.durations, dtype=float)
    if gait.dynamic:
        d_g = dynamic_character(gait_character if np.isfinite(gait_character) else 0.5)
        d = np.clip(d - d_g * cfg.character_stretch, cfg.stance_min, cfg.stance_max)
    return np.concatenate([gait.offsets, d, [gait.period_s]])


def initial_gait_state(target: np.ndarray) -> np.ndarray:
    """Gait state at phase 0 with the target gait already in place."""
    return np.concatenate([[0.0], target])


def _wrap_half(x: np.ndarray) -> np.ndarray:
    """x mapped into [-0.5, 0.5): the shortest way round the cycle."""
    return (x + 0.5) % 1.0 - 0.5


def advance_gait(cfg: PlannerConfig, state: np.ndarray, target: np.ndarray, dt: float) -> np.ndarray:
    """One step of the gait state by dt: phi_g += dt / T, offsets and stance fractions slewed.

    The period is taken from the target at once (phi_g stays continuous whatever T is).
    """
    period = float(target[8])
    step = dt / period
    offsets, stance = state[1:5], state[5:9]
    # minimum(maximum()): np.clip's numbers without its wrapper (this runs N + 1 times a planner tick).
    lim_off, lim_st = cfg.offset_rate * step, cfg.stance_rate * step
    d_off = np.minimum(np.maximum(_wrap_half(target[0:4] - offsets), -lim_off), lim_off)
    d_st = np.minimum(np.maximum(target[4:8] - stance, -lim_st), lim_st)
    out = np.empty(GAIT_STATE_SIZE)
    out[0] = (state[0] + step) % 1.0
    out[1:5] = (offsets + d_off) % 1.0
    new_stance = stance + d_st
    # Into and out of stand (stance fraction 1) the fraction is not slewed, which would make short
    # swings; it is switched while that changes no contact state: into stand as soon as the leg is
    # in contact, out of stand as soon as the leg's phase is inside the new gait's contact.
    phi = (out[0] - out[1:5]) % 1.0
    to_stand, from_stand = target[4:8] >= _ALWAYS, stance >= _ALWAYS
    new_stance = np.where(to_stand & (phi < new_stance), 1.0, new_stance)
    new_stance = np.where(from_stand & ~to_stand, np.where(phi < target[4:8], target[4:8], 1.0), new_stance)
    out[5:9] = new_stance
    out[9] = period
    return out


def leg_phases(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per leg: (contact s_phi (1/0), sub-phase in [0, 1), stance_s, swing_s) (Eq. 4.8's phase).

    The sub-phase is the progress through the current contact or swing. A leg whose stance
    fraction is 1 (stand) is always in contact; its sub-phase is the leg phase and swing_s is 0.
    """
    phi, d, always, contact = _contact(state)
    period = state[9]
    swing_frac = np.maximum(1.0 - d, 1e-9)
    sub = np.where(always, phi, np.where(contact, phi / np.maximum(d, 1e-9), (phi - d) / swing_frac))
    stance_s = d * period
    swing_s = np.where(always, 0.0, (1.0 - d) * period)
    return contact.astype(float), np.clip(sub, 0.0, 1.0), stance_s, swing_s


def _contact(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(leg phase, stance fraction, always-in-contact, contact) of `leg_phases`."""
    phi = (state[0] - state[1:5]) % 1.0
    phi = np.where(phi > 1.0 - 1e-9, 0.0, phi)  # phases summed from k dt land on the boundaries
    d = state[5:9]
    always = d >= _ALWAYS
    return phi, d, always, always | (phi < d - 1e-9)


def contact_trajectory(cfg: PlannerConfig, state: np.ndarray, target: np.ndarray,
                       n: int) -> tuple[np.ndarray, float]:
    """S_ref (n, 4) and the horizon step dt = T / n (5.1.3): one full gait cycle in the horizon.

    Row k is the contact planned during step k, i.e. on [t + k dt, t + (k + 1) dt), sampled at
    its start (row 0 is the contact now). The gait change in progress is predicted with the same
    advance_gait the planner runs, so the plan and the later ticks agree.
    """
    dt = float(target[8]) / n
    s_ref = np.empty((n, 4))
    s = state
    for k in range(n):
        s_ref[k] = _contact(s)[3]  # leg_phases(s)[0], without the sub-phases
        s = advance_gait(cfg, s, target, dt)
    return s_ref, dt


def schedule_phase(contact: np.ndarray, sub: np.ndarray, swing_s: np.ndarray) -> np.ndarray:
    """The phase the estimator's contact_schedule carries: the sub-phase, or -1 ("no phase",
    P(c) = s_phi) for legs that never swing (stand), so pure driving is trusted as contact."""
    return np.where((swing_s <= 0.0) & (contact > 0.5), -1.0, sub)
