"""Gaits as data (thesis 5.1.3, Figure 5.4): per-leg offsets and stance durations.

Fractions of one gait cycle, legs in the order FR, FL, HR, HL. Values are those of
Cheetah-Software's Gait.cpp (reference/mini_cheetah.md) for the gaits it shares with
the thesis, except walk, whose stance is 0.75 so that three legs are in contact at
once as the thesis describes; amble is the thesis's extra gait (walk phasing, shorter
stance). `stand` keeps every leg in contact (pure driving).
"""

from __future__ import annotations

from dataclasses import dataclass

from hybrid_drake.config.scenario import GAIT_NAMES


@dataclass(frozen=True)
class Gait:
    offsets: tuple[float, float, float, float]  # phase at which each leg's stance starts
    durations: tuple[float, float, float, float]  # stance fraction of the cycle
    period_s: float  # default cycle time, s (thesis: 350-500 ms for all but walk)
    # Whether the dynamic character d_g stretches contact against swing (Figure 5.5): not for walk
    # (thesis 5.1.3) and not for stand, which never swings.
    dynamic: bool = True


GAITS: dict[str, Gait] = {
    "stand": Gait((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0), 0.4, dynamic=False),
    "trot": Gait((0.0, 0.5, 0.5, 0.0), (0.5, 0.5, 0.5, 0.5), 0.4),
    "bound": Gait((0.5, 0.5, 0.0, 0.0), (0.4, 0.4, 0.4, 0.4), 0.4),
    "pronk": Gait((0.0, 0.0, 0.0, 0.0), (0.4, 0.4, 0.4, 0.4), 0.4),
    "pace": Gait((0.5, 0.0, 0.5, 0.0), (0.5, 0.5, 0.5, 0.5), 0.4),
    "walk": Gait((0.0, 0.3, 0.5, 0.8), (0.75, 0.75, 0.75, 0.75), 0.8, dynamic=False),
    "amble": Gait((0.0, 0.3, 0.5, 0.8), (0.6, 0.6, 0.6, 0.6), 0.45),
    "gallop": Gait((0.0, 0.2, 0.7, 0.9), (0.4, 0.4, 0.4, 0.4), 0.4),
}

assert tuple(GAITS) == GAIT_NAMES, "config.scenario.GAIT_NAMES must name exactly the gaits of this table"
