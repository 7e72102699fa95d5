"""The contact planner's gait arithmetic (thesis 5.1.3, contact_planner.py) as compiled kernels
(hybrid_drake/model/jit.py, issue 10), for the trajectory and contact planner and the driving assistant.

Same arithmetic as contact_planner.py's numpy functions, which stay the reference the tests hold
these to (tests/test_planning_kernels.py). The gait table and the PlannerConfig's values are packed
once by `pack_gaits` / `pack_gait_config`.
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.config.locomotion_config import PlannerConfig
from hybrid_drake.model.jit import kernel
from hybrid_drake.planning.contact_planner import _ALWAYS, _GAIT_LIST, GAIT_STATE_SIZE

# pack_gait_config's layout.
_OFFSET_RATE, _STANCE_RATE, _STRETCH, _ST_MIN, _ST_MAX = range(5)
_BIG = np.finfo(np.float64).max


def pack_gait_config(cfg: PlannerConfig) -> np.ndarray:
    return np.array([cfg.offset_rate, cfg.stance_rate, cfg.character_stretch, cfg.stance_min, cfg.stance_max],
                    dtype=float)


def pack_gaits() -> np.ndarray:
    """(G, 10) rows of GAIT_NAMES' gaits: offsets (4), stance fractions (4), period, dynamic (1/0)."""
    return np.array([[*g.offsets, *g.durations, g.period_s, 1.0 if g.dynamic else 0.0] for g in _GAIT_LIST],
                    dtype=float)


@kernel
def finite_or_zero(x: float) -> float:
    """np.nan_to_num of one number: NaN 0, +-inf the largest finite float."""
    if x != x:
        return 0.0
    if x > _BIG:
        return _BIG
    if x < -_BIG:
        return -_BIG
    return x


@kernel
def gait_target_k(gc: np.ndarray, gaits: np.ndarray, gait_index: float, gait_character: float) -> np.ndarray:
    """contact_planner.gait_target: (o (4), d (4), T) of the gait asked for; outside the table, stand (row 0)."""
    i = 0
    if np.isfinite(gait_index) and -1.0 < gait_index < gaits.shape[0]:
        i = int(np.round(gait_index))
        if i < 0 or i >= gaits.shape[0]:
            i = 0
    out = gaits[i, 0:9].copy()
    if gaits[i, 9] > 0.5:
        character = gait_character if np.isfinite(gait_character) else 0.5
        d_g = min(max(2.0 * character - 1.0, -1.0), 1.0)
        for j in range(4, 8):
            out[j] = min(max(out[j] - d_g * gc[_STRETCH], gc[_ST_MIN]), gc[_ST_MAX])
    return out


@kernel
def _wrap_half(x: float) -> float:
    return (x + 0.5) % 1.0 - 0.5


@kernel
def advance_gait_k(gc: np.ndarray, state: np.ndarray, target: np.ndarray, dt: float) -> np.ndarray:
    """contact_planner.advance_gait: one step of the gait state by dt."""
    period = target[8]
    step = dt / period
    lim_off, lim_st = gc[_OFFSET_RATE] * step, gc[_STANCE_RATE] * step
    out = np.empty(GAIT_STATE_SIZE)
    out[0] = (state[0] + step) % 1.0
    for i in range(4):
        d_off = min(max(_wrap_half(target[i] - state[1 + i]), -lim_off), lim_off)
        out[1 + i] = (state[1 + i] + d_off) % 1.0
    for i in range(4):
        stance, goal = state[5 + i], target[4 + i]
        new_stance = stance + min(max(goal - stance, -lim_st), lim_st)
        # Into and out of stand the fraction is switched, not slewed (contact_planner.advance_gait).
        phi = (out[0] - out[1 + i]) % 1.0
        to_stand, from_stand = goal >= _ALWAYS, stance >= _ALWAYS
        if to_stand and phi < new_stance:
            new_stance = 1.0
        if from_stand and not to_stand:
            new_stance = goal if phi < goal else 1.0
        out[5 + i] = new_stance
    out[9] = period
    return out


@kernel
def contact_k(state: np.ndarray, i: int) -> tuple[float, float, bool, bool]:
    """contact_planner._contact of leg i: (leg phase, stance fraction, always in contact, contact)."""
    phi = (state[0] - state[1 + i]) % 1.0
    if phi > 1.0 - 1e-9:  # phases summed from k dt land on the boundaries
        phi = 0.0
    d = state[5 + i]
    always = d >= _ALWAYS
    return phi, d, always, always or phi < d - 1e-9


@kernel
def leg_phases_k(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """contact_planner.leg_phases: per leg (contact, sub-phase, stance_s, swing_s)."""
    contact, sub, stance_s, swing_s = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    period = state[9]
    for i in range(4):
        phi, d, always, c = contact_k(state, i)
        if always:
            x = phi
        elif c:
            x = phi / max(d, 1e-9)
        else:
            x = (phi - d) / max(1.0 - d, 1e-9)
        contact[i] = 1.0 if c else 0.0
        sub[i] = min(max(x, 0.0), 1.0)
        stance_s[i] = d * period
        swing_s[i] = 0.0 if always else (1.0 - d) * period
    return contact, sub, stance_s, swing_s


@kernel
def contact_trajectory_k(gc: np.ndarray, state: np.ndarray, target: np.ndarray, n: int) -> tuple[np.ndarray, float]:
    """contact_planner.contact_trajectory: S_ref (n, 4) over one gait cycle and its step dt = T / n."""
    dt = target[8] / n
    s_ref = np.empty((n, 4))
    s = state.copy()
    for k in range(n):
        for i in range(4):
            s_ref[k, i] = 1.0 if contact_k(s, i)[3] else 0.0
        s = advance_gait_k(gc, s, target, dt)
    return s_ref, dt


def warm_up_gait(gc: np.ndarray, gaits: np.ndarray, n: int) -> None:
    """Compile (or load) the gait kernels with the loop's signatures: advance_gait_k also with a
    read-only state, a slice of Drake's discrete state as get_value() hands it over."""
    from hybrid_drake.model.jit import warm_up

    state = np.zeros(GAIT_STATE_SIZE)
    state[5:], frozen = 1.0, np.array(state)
    frozen.flags.writeable = False
    target = gait_target_k(gc, gaits, 0.0, 0.5)
    warm_up((gait_target_k, (gc, gaits, np.float64(1.0), np.float64(0.5))),
            (advance_gait_k, (gc, frozen, target, 0.01)), (advance_gait_k, (gc, state, target, 0.01)),
            (leg_phases_k, (state,)),
            (contact_trajectory_k, (gc, state, target, n)))
