"""Typed configuration of the locomotion controller's blocks (thesis 5.1, 5.2, 5.4-5.6):
`controller.planner`, `controller.footstep`, `controller.mpc`, `controller.wbic`. Each field has
its unit and why its value; check() returns (key, problem) with `not lo <= v <= hi` so NaN fails."""

from __future__ import annotations

from dataclasses import dataclass


def _ranges(obj, bounds: dict[str, tuple[float, float]]) -> list[tuple[str, str]]:
    """(key, problem) for every scalar field outside its [lo, hi]; lists are checked element-wise."""
    out = []
    for key, (lo, hi) in bounds.items():
        value = getattr(obj, key)
        values = value if isinstance(value, list) else [value]
        if not all(lo <= float(v) <= hi for v in values):
            out.append((key, f"must be in [{lo:g}, {hi:g}]"))
    return out


@dataclass
class PlannerConfig:
    """Trajectory and contact planner (5.1.2, 5.1.3)."""

    track_distance: float = 0.15  # m, p^dist of Eq. 5.9 (thesis: 15 cm)
    track_angle: float = 0.10472  # rad, theta^dist of Eq. 5.9 (thesis: 6 degrees)

    def check(self) -> list[tuple[str, str]]:
        return _ranges(self, {"track_distance": (0.0, 1.0), "track_angle": (0.0, 1.0)})


@dataclass
class FootstepConfig:
    """Footstep planner and swing trajectory (5.2)."""

    swing_height: float = 0.06  # m, z_apex^gait until the driving assistant sets it (Cheetah-Software: 0.06)
    phi_apex: float = 0.38  # -, swing phase of the apex (thesis 5.2.3)

    def check(self) -> list[tuple[str, str]]:
        return _ranges(self, {"swing_height": (0.0, 0.3), "phi_apex": (0.05, 0.95)})


@dataclass
class MpcConfig:
    """Model predictive controller (5.4)."""

    horizon_steps: int = 10  # N; the step dt is the gait cycle / N, so one full cycle is in the horizon

    def check(self) -> list[tuple[str, str]]:
        return _ranges(self, {"horizon_steps": (2, 60)})


@dataclass
class WbicConfig:
    """Whole-body impulse control (3.2.1, 5.5) and the wheel controller (5.6)."""

    def check(self) -> list[tuple[str, str]]:
        return []
