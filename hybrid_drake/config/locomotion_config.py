"""Typed configuration of the locomotion controller's blocks (thesis 5.1, 5.2, 5.4-5.6):
`controller.planner`, `controller.footstep`, `controller.mpc`, `controller.wbic`. Each field has
its unit and why its value; check() returns (key, problem) with `not lo <= v <= hi` so NaN fails."""

from __future__ import annotations

from dataclasses import dataclass, field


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


def _cheetah_q() -> list[float]:
    # Cheetah-Software's convex MPC weights (reference/mini_cheetah.md) over the state of Eq. 5.6:
    # roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz. Height and yaw dominate; no weight on the
    # roll/pitch rates, the angles themselves regulate them.
    return [0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1]


@dataclass
class MpcConfig:
    """Model predictive controller (5.4)."""

    horizon_steps: int = 10  # N; the step dt is the gait cycle / N, so one full cycle is in the horizon
    # Q of Eq. 3.3 per state element (unit: 1/(state unit)^2, relative): Cheetah-Software's values.
    state_weights: list[float] = field(default_factory=_cheetah_q)
    # R of Eq. 3.3, the same on every force component, 1/N^2 relative to Q: Cheetah-Software's alpha.
    force_weight: float = 4e-5
    mu: float = 0.4  # -, friction coefficient of the pyramid of Eq. 5.49 (Cheetah-Software: 0.4)
    # N, f_max of Eq. 5.49: Cheetah-Software's 120 N for the 10 kg Mini Cheetah scaled by mass to our
    # 12.5 kg (1.2 m g per leg, so two legs can carry a landing).
    f_max: float = 150.0
    # OSQP tolerances, relative to the scaled cost (see mpc.py: the cost is normalised so that its
    # Hessian's diagonal is about 1). 1e-5 keeps the forces within about 0.1 N of the exact optimum.
    osqp_eps_abs: float = 1e-5
    osqp_eps_rel: float = 1e-5
    # Iteration cap: a trot QP converges in a few hundred iterations; hitting the cap is a solve fault.
    osqp_max_iter: int = 4000
    # OSQP's active-set polishing: off, since OSQP prints a line on every solve without an active
    # constraint (standing), and the tolerances above already give forces to about 0.01 N.
    osqp_polish: bool = False
    # OSQP's Ruiz equilibration passes: none, since mpc.py normalises the cost itself and the
    # friction rows are already well scaled; measured 60 instead of 125 iterations on a trot QP.
    osqp_scaling: int = 0
    # Programs kept per S_ref pattern (mpc.py); a periodic gait needs at most N, gait changes a few more.
    program_cache_size: int = 128

    def check(self) -> list[tuple[str, str]]:
        out = _ranges(self, {"horizon_steps": (2, 60), "state_weights": (0.0, 1e4), "force_weight": (1e-9, 1.0),
                             "mu": (0.05, 2.0), "f_max": (1.0, 1000.0), "osqp_eps_abs": (1e-10, 1e-2),
                             "osqp_eps_rel": (1e-10, 1e-2), "osqp_max_iter": (10, 100000), "osqp_scaling": (0, 100),
                             "program_cache_size": (1, 10000)})
        if len(self.state_weights) != 12:
            out.append(("state_weights", "needs 12 weights (roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz)"))
        return out


@dataclass
class WbicConfig:
    """Whole-body impulse control (3.2.1, 5.5) and the wheel controller (5.6)."""

    def check(self) -> list[tuple[str, str]]:
        return []
