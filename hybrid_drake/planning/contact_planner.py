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

The gait state, the target and the packed table and config are plain vectors in the layouts
GaitState, GaitTarget, GaitRow and GaitParam below; every function here is a compiled kernel
(model/jit.py) but `initial_gait_state` and the packing, which run once.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from hybrid_drake.config.locomotion_config import PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.planning.gaits import GAITS

# The gait state: phi_g, offsets o_i (4 from `offset`), stance fractions d_i (4 from `stance`), period T.
GaitState = IntEnum("GaitState", {"phase": 0, "offset": 1, "stance": 5, "period": 9})
GAIT_STATE_SIZE = 10
# A gait target (what a gait asks for, `gait_target`): offsets (4), stance fractions (4), period.
GaitTarget = IntEnum("GaitTarget", {"offset": 0, "stance": 4, "period": 8})
GAIT_TARGET_SIZE = 9
# A row of the packed gait table (`pack_gaits`): the target's 9 numbers, then dynamic (1/0).
GaitRow = IntEnum("GaitRow", {"offset": 0, "stance": 4, "period": 8, "dynamic": 9})
# The driving assistant's assistant_gait port (Eq. 5.39, 5.40): a period, then the stance fraction per
# leg, which replace a GaitTarget's (trajectory_contact_system.planner_tick).
AssistantGait = IntEnum("AssistantGait", {"period": 0, "stance": 1})
ASSISTANT_GAIT_SIZE = 5
# pack_gait_config's layout.
GaitParam = IntEnum("GaitParam", ["offset_rate", "stance_rate", "character_stretch", "stance_min", "stance_max"],
                    start=0)
S, T, R, C = GaitState, GaitTarget, GaitRow, GaitParam
# The state is the phase, then a target's layout (initial_gait_state).
assert S.offset == T.offset + 1 and S.stance == T.stance + 1 and S.period == T.period + 1 == GAIT_TARGET_SIZE

_ALWAYS = 1.0 - 1e-9  # a stance fraction at or above this never swings (stand)
_BIG = np.finfo(np.float64).max
_GAIT_LIST = [GAITS[name] for name in GAIT_NAMES]


def pack_gait_config(cfg: PlannerConfig) -> np.ndarray:
    """The PlannerConfig's gait values in GaitParam's order."""
    return np.array([cfg.offset_rate, cfg.stance_rate, cfg.character_stretch, cfg.stance_min, cfg.stance_max],
                    dtype=float)


def pack_gaits() -> np.ndarray:
    """(G, 10) rows (GaitRow) of GAIT_NAMES' gaits: offsets (4), stance fractions (4), period, dynamic (1/0)."""
    return np.array([[*g.offsets, *g.durations, g.period_s, 1.0 if g.dynamic else 0.0] for g in _GAIT_LIST],
                    dtype=float)


def initial_gait_state(target: np.ndarray) -> np.ndarray:
    """Gait state at phase 0 with the target gait already in place."""
    return np.concatenate([[0.0], target])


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
def dynamic_character(gait_character: float) -> float:
    """d_g in [-1, 1] from the scenario's gait_character in [0, 1] (Figure 5.5; module docstring)."""
    return min(max(2.0 * gait_character - 1.0, -1.0), 1.0)


@kernel
def gait_target(gc: np.ndarray, gaits: np.ndarray, gait_index: float, gait_character: float) -> np.ndarray:
    """Offsets, stance fractions and period the gait asks for (GaitTarget), from the packed table.

    The stance fractions are the table's, stretched by the dynamic character (Figure 5.5):
    d = clip(d_table - d_g character_stretch, stance_min, stance_max). An index outside the table
    falls back to stand (row 0); a non-finite character counts as 0.5 (d_g = 0).
    """
    i = 0
    if np.isfinite(gait_index) and -1.0 < gait_index < gaits.shape[0]:
        i = int(np.round(gait_index))
        if i < 0 or i >= gaits.shape[0]:
            i = 0
    out = gaits[i, R.offset:R.period + 1].copy()
    if gaits[i, R.dynamic] > 0.5:
        d_g = dynamic_character(gait_character if np.isfinite(gait_character) else 0.5)
        for j in range(T.stance, T.stance + 4):
            out[j] = min(max(out[j] - d_g * gc[C.character_stretch], gc[C.stance_min]), gc[C.stance_max])
    return out


@kernel
def _wrap_half(x: float) -> float:
    """x mapped into [-0.5, 0.5): the shortest way round the cycle."""
    return (x + 0.5) % 1.0 - 0.5


@kernel
def advance_gait(gc: np.ndarray, state: np.ndarray, target: np.ndarray, dt: float) -> np.ndarray:
    """One step of the gait state by dt: phi_g += dt / T, offsets and stance fractions slewed
    towards the target at offset_rate and stance_rate (module docstring).

    The period is taken from the target at once (phi_g stays continuous whatever T is). Into and out
    of stand (stance fraction 1) the fraction is not slewed, which would make short swings; it is
    switched while that changes no contact state: into stand as soon as the leg is in contact, out
    of stand as soon as the leg's phase is inside the new gait's contact.
    """
    period = target[T.period]
    step = dt / period
    lim_off, lim_st = gc[C.offset_rate] * step, gc[C.stance_rate] * step
    out = np.empty(GAIT_STATE_SIZE)
    out[S.phase] = (state[S.phase] + step) % 1.0
    for i in range(4):
        d_off = min(max(_wrap_half(target[T.offset + i] - state[S.offset + i]), -lim_off), lim_off)
        out[S.offset + i] = (state[S.offset + i] + d_off) % 1.0
    for i in range(4):
        stance, goal = state[S.stance + i], target[T.stance + i]
        new_stance = stance + min(max(goal - stance, -lim_st), lim_st)
        phi = (out[S.phase] - out[S.offset + i]) % 1.0
        to_stand, from_stand = goal >= _ALWAYS, stance >= _ALWAYS
        if to_stand and phi < new_stance:
            new_stance = 1.0
        if from_stand and not to_stand:
            new_stance = goal if phi < goal else 1.0
        out[S.stance + i] = new_stance
    out[S.period] = period
    return out


@kernel
def leg_contact(state: np.ndarray, i: int) -> tuple[float, float, bool, bool]:
    """Leg i's (phase phi_i = (phi_g - o_i) mod 1, stance fraction d_i, always in contact, contact):
    in contact while phi_i < d_i, always for a stance fraction of 1 (stand)."""
    phi = (state[S.phase] - state[S.offset + i]) % 1.0
    if phi > 1.0 - 1e-9:  # phases summed from k dt land on the boundaries
        phi = 0.0
    d = state[S.stance + i]
    always = d >= _ALWAYS
    return phi, d, always, always or phi < d - 1e-9


@kernel
def leg_phases(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per leg: (contact s_phi (1/0), sub-phase in [0, 1], stance_s, swing_s) (Eq. 4.8's phase).

    The sub-phase is the progress through the current contact (phi_i / d_i) or swing
    ((phi_i - d_i) / (1 - d_i)). A leg whose stance fraction is 1 (stand) is always in contact;
    its sub-phase is the leg phase and swing_s is 0.
    """
    contact, sub, stance_s, swing_s = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    period = state[S.period]
    for i in range(4):
        phi, d, always, c = leg_contact(state, i)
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
def contact_trajectory(gc: np.ndarray, state: np.ndarray, target: np.ndarray, n: int) -> tuple[np.ndarray, float]:
    """S_ref (n, 4) and the horizon step dt = T / n (5.1.3): one full gait cycle in the horizon.

    Row k is the contact planned during step k, i.e. on [t + k dt, t + (k + 1) dt), sampled at
    its start (row 0 is the contact now). The gait change in progress is predicted with the same
    advance_gait the planner runs, so the plan and the later ticks agree.
    """
    dt = target[T.period] / n
    s_ref = np.empty((n, 4))
    s = state.copy()
    for k in range(n):
        for i in range(4):
            s_ref[k, i] = 1.0 if leg_contact(s, i)[3] else 0.0
        s = advance_gait(gc, s, target, dt)
    return s_ref, dt


def warm_up_gait(gc: np.ndarray, gaits: np.ndarray, n: int) -> None:
    """Compile (or load) the gait kernels with the loop's signatures: advance_gait also with a
    read-only state, a slice of Drake's discrete state as get_value() hands it over."""
    state = np.zeros(GAIT_STATE_SIZE)
    state[S.stance:], frozen = 1.0, np.array(state)
    frozen.flags.writeable = False
    target = gait_target(gc, gaits, 0.0, 0.5)
    warm_up((gait_target, (gc, gaits, np.float64(1.0), np.float64(0.5))),
            (advance_gait, (gc, frozen, target, 0.01)), (advance_gait, (gc, state, target, 0.01)),
            (leg_phases, (state,)),
            (contact_trajectory, (gc, state, target, n)))
