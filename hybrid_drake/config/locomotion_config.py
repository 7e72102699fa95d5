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


@dataclass
class MpcConfig:
    """Model predictive controller (5.4)."""

    horizon_steps: int = 10  # N; the step dt is the gait cycle / N, so one full cycle is in the horizon

    def check(self) -> list[tuple[str, str]]:
        return _ranges(self, {"horizon_steps": (2, 60)})


def _vec3(obj, keys: tuple[str, ...], lo: float, hi: float) -> list[tuple[str, str]]:
    """(key, problem) for every 3-vector field that is not 3 values in [lo, hi] (NaN fails)."""
    out = []
    for key in keys:
        v = getattr(obj, key)
        if len(v) != 3 or not all(lo <= float(g) <= hi for g in v):
            out.append((key, f"needs 3 values (x, y, z) in [{lo:g}, {hi:g}]"))
    return out


@dataclass
class WbicConfig:
    """Whole-body impulse control (3.2.1, 5.5) and the wheel controller (5.6).

    Task gains are per axis (x, y, z in G; roll, pitch, yaw axes for the orientation), Eq. 3.18.
    Start values are Cheetah-Software's (WBC_Ctrl / LocomotionCtrl, reference/mini_cheetah.md);
    the thesis (5.5) only says jumping wants a stiffer body z and driving-stepping stiffer feet.
    """

    kp_orientation: list[float] = field(default_factory=lambda: [100.0, 100.0, 100.0])  # 1/s^2, Cheetah's
    kd_orientation: list[float] = field(default_factory=lambda: [10.0, 10.0, 10.0])  # 1/s: zeta 0.5 at kp 100
    kp_position: list[float] = field(default_factory=lambda: [100.0, 100.0, 100.0])  # 1/s^2, Cheetah's body Kp
    kd_position: list[float] = field(default_factory=lambda: [10.0, 10.0, 10.0])  # 1/s, Cheetah's body Kd
    # 1/s^2 and 1/s: Cheetah's foot gains; a swing lasts ~0.2 s, so the foot error must close in ~20 ms.
    kp_foot: list[float] = field(default_factory=lambda: [500.0, 500.0, 500.0])
    kd_foot: list[float] = field(default_factory=lambda: [10.0, 10.0, 10.0])
    # 1/s^2, body z gain while jumping (thesis 5.5: larger); 3x the stepping gain until the jump issue tunes it.
    kp_position_z_jump: float = 300.0
    # -, Q of Eq. 3.19 per floating-base coordinate: Cheetah's W_floating 0.1 makes relaxing the base
    # 10x cheaper than changing the MPC's forces, so the MPC's forces win over the body tasks.
    floating_base_weight: float = 0.1
    # -, Q while jumping: thesis 5.5 asks for a smaller Q than driving-stepping; 10x smaller as a start.
    floating_base_weight_jump: float = 0.01
    reaction_force_weight: float = 1.0  # 1/N^2 (relative), Q_r of Eq. 3.19: Cheetah's W_rf 1.0
    mu: float = 0.4  # -, friction pyramid of the refined forces: Cheetah's (and the MPC's) 0.4, below the plant's 0.8
    f_max: float = 120.0  # N, normal force bound per wheel: the MPC's bound in Cheetah-Software
    pinv_threshold: float = 1e-3  # -, singular values below this are dropped in every pseudo-inverse (Cheetah's)
    # -, column scale of the wheel joints in the kinematic pass (Eq. 3.12/3.13): with it the minimum-norm
    # solution rolls the wheels rather than sweeping the legs when the body moves along the wheels' heading
    # (unscaled, one rad of hip moves the body ~0.3 m and one rad of wheel only 0.05 m).
    wheel_motion_scale: float = 30.0
    qp_eps: float = 1e-5  # -, OSQP's eps_abs and eps_rel: 1e-5 of ~30 N forces is far below what the joints resolve
    qp_max_iter: int = 400  # OSQP iterations; a solve that does not converge falls back to the MPC's forces
    # Joint PD while the locomotion controller runs (Cheetah-Software's low WBIC gains: the torques of Eq. 3.20
    # do the work, the PD only keeps the joints near q_cmd; thesis 3.2.1). abad, hip, knee.
    joint_kp: list[float] = field(default_factory=lambda: [3.0, 3.0, 3.0])  # N m/rad
    joint_kd: list[float] = field(default_factory=lambda: [1.0, 0.2, 0.2])  # N m s/rad

    def check(self) -> list[tuple[str, str]]:
        out = _vec3(self, ("kp_orientation", "kp_position", "kp_foot"), 0.0, 5000.0)
        out += _vec3(self, ("kd_orientation", "kd_position", "kd_foot"), 0.0, 500.0)
        out += _vec3(self, ("joint_kp",), 0.0, 500.0) + _vec3(self, ("joint_kd",), 0.0, 50.0)
        out += _ranges(self, {"kp_position_z_jump": (0.0, 5000.0), "floating_base_weight": (1e-6, 1e6),
                              "floating_base_weight_jump": (1e-6, 1e6), "reaction_force_weight": (1e-6, 1e6),
                              "mu": (0.05, 2.0), "f_max": (1.0, 1000.0), "pinv_threshold": (1e-9, 0.1),
                              "wheel_motion_scale": (1.0, 1000.0), "qp_eps": (1e-9, 1e-2),
                              "qp_max_iter": (10, 100000)})
        return out
