"""Typed configuration of the locomotion controller's blocks (thesis 5.1, 5.2, 5.4-5.6):
`controller.planner`, `controller.footstep`, `controller.mpc`, `controller.wbic`, `controller.assistant`. Each field has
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

    track_distance: float = 0.15  # m, p^dist of Eq. 5.9 (thesis: 15 cm), xy distance track <-> estimate
    track_angle: float = 0.10472  # rad, theta^dist of Eq. 5.9 (thesis: 6 degrees), heading track <-> estimate
    # Horizontal compensation (Eq. 5.10): leaky integral of the roll/pitch error, I_k = leak I_{k-1} + k_i e dt.
    comp_time_constant: float = 1.0  # s, leak = exp(-dt / tau): forgets errors older than ~1 s (a few gait cycles)
    comp_gain: float = 1.0  # 1/s, k_i: the integral settles at k_i tau e = e for a constant error e
    # alpha = |v_d + v_g| / comp_speed (Eq. 5.10, "alpha ~ |v|" made dimensionless): full compensation
    # of a steady error at this speed, none at rest where the MPC alone holds roll and pitch.
    comp_speed: float = 2.0  # m/s
    comp_max: float = 0.1  # rad, |theta^comp| bound: compensation corrects model error, not a fall
    # Gait changes (5.1.3): offsets and stance fractions move towards the new gait at these rates, in
    # cycles per cycle. Offset rate < 1 keeps every leg's phase moving forward; stance rate <= 1 -
    # offset rate keeps every sub-phase monotone (contact_planner.advance_gait proves it).
    offset_rate: float = 0.5  # -, a half-cycle offset change (trot -> pace) takes one cycle
    stance_rate: float = 0.25  # -, trot (0.5) -> stand (1.0) takes two cycles
    # Dynamic character (Figure 5.5): stance fraction = table value - d_g * character_stretch, d_g in [-1, 1].
    character_stretch: float = 0.15  # cycle fraction: trot 0.35..0.65 (trot-run .. trot-walk)
    stance_min: float = 0.25  # -, shortest stance fraction any d_g may give (some contact every cycle)
    stance_max: float = 0.85  # -, longest (a swing still lasts 15 % of the cycle, 60 ms at 0.4 s)

    def check(self) -> list[tuple[str, str]]:
        out = _ranges(self, {"track_distance": (0.0, 1.0), "track_angle": (0.0, 1.0),
                             "comp_time_constant": (0.01, 100.0), "comp_gain": (0.0, 100.0),
                             "comp_speed": (0.1, 20.0), "comp_max": (0.0, 0.5), "offset_rate": (0.01, 0.9),
                             "stance_rate": (0.01, 1.0), "character_stretch": (0.0, 0.5),
                             "stance_min": (0.05, 1.0), "stance_max": (0.05, 0.99)})
        if self.stance_rate > 1.0 - self.offset_rate:
            out.append(("stance_rate", "must be <= 1 - offset_rate (sub-phases would run backwards)"))
        if self.stance_min > self.stance_max:
            out.append(("stance_min", "must be <= stance_max"))
        return out


@dataclass
class FootstepConfig:
    """Footstep planner and swing trajectory (5.2)."""

    swing_height: float = 0.06  # m, z_apex^gait until the driving assistant sets it (Cheetah-Software: 0.06)
    phi_apex: float = 0.38  # -, swing phase of the apex (thesis 5.2.3)
    k1: float = 0.03  # s, velocity feedback gain of Eq. 5.24 (Cheetah-Software's 0.03 on v - v_des)
    k2: float = 0.03  # s, shoulder-velocity gain of Eq. 5.24 (no published value: same as k1)
    max_offset: float = 0.3  # m, |p_off| per xy axis (Eq. 5.23 clamped as Cheetah-Software does): leg reach
    # Swing-leg retraction: xy splines end at this swing phase, z lands at 1 (thesis 5.2.3 gives no value).
    xy_finish: float = 0.8  # -
    # Free parameter c of the z quartics u(s) = (3 + c) s^2 - (2 + 2c) s^3 + c s^4 (footstep_kernels.swing_leg):
    # c = 0 is the cubic, c in [-3, 3] keeps u monotone. Lift-off: u"(0) = 2 (3 + c), the foot leaves fast;
    # landing, apex -> ground: |u"(1)| = 6 - 2c at touch-down, the foot arrives softly.
    lift_shape: float = 2.0  # -, u''(0) = 10 instead of the cubic's 6
    land_shape: float = 2.0  # -, touch-down deceleration 2 instead of the cubic's 6 (x swing height)
    # p_planner of Eq. 5.34, R frame: a small +z stops the z-swing just above the ground (softer impact).
    landing_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m
    # A stance wheel's planned point is re-anchored at the measured contact point when the two differ
    # by more than this: at start-up (the hold behaviour moves the wheels) or after a slide. Larger than
    # the errors the driving assistant corrects by rolling (5.3), so it does not hide them.
    reanchor_distance: float = 0.15  # m
    # Where Eq. 5.23's landing offset is measured from: false, the planned shoulder (Eq. 5.29, body on
    # the track of Eq. 5.9, as the thesis has it); true, the estimated shoulder, as Cheetah-Software
    # places its footsteps. The track may lie up to track_distance (15 cm) from the body after a push;
    # a step under the planned shoulder then lands beside the body. Measured on push_while_driving
    # (issue #11): cross-track error 2 s after the push 0.008 m with it, 0.034 m without (both recover);
    # off by default, so the stepping scenarios keep the thesis's landings.
    landing_from_estimate: bool = False

    def check(self) -> list[tuple[str, str]]:
        out = _ranges(self, {"swing_height": (0.0, 0.3), "phi_apex": (0.05, 0.95), "k1": (0.0, 1.0),
                             "k2": (0.0, 1.0), "max_offset": (0.0, 0.5), "xy_finish": (0.1, 1.0),
                             "lift_shape": (-3.0, 3.0), "land_shape": (-3.0, 3.0),
                             "landing_offset": (-0.1, 0.1), "reanchor_distance": (0.01, 1.0)})
        if len(self.landing_offset) != 3:
            out.append(("landing_offset", "needs 3 numbers (x, y, z), m"))
        return out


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


@dataclass
class AssistantConfig:
    """Driving assistant (5.3): leg utility, stance-leg correction and the dynamic gait variables."""

    # On by default for driving-stepping; off gives the plain gait (the comparison of issue #11).
    enabled: bool = True
    # m, sigma of Eq. 5.36 along the rolling direction: the wheel can roll an x error away (Eq. 5.37),
    # so 4 cm of it costs only 0.88 of the utility. The legs bend about 4 cm back while the robot
    # speeds up to 1.5 m/s (measured, drive_only): with 0.05 m that cost 0.68, enough to swing.
    sigma_x: float = 0.08
    # m, sigma across it: the wheel cannot roll sideways, so 2 cm already costs 0.61 (Figure 5.7).
    sigma_y: float = 0.02
    # s, time constant of the low-pass f of Eq. 5.35: a few WBIC settling times (~20 ms), so the
    # 80 Hz foot error's chatter at touch-down does not reach the gait, a push still does in ~0.1 s.
    filter_time_constant: float = 0.05
    # 1/s, k_p of Eq. 5.37: a 1 cm error along the wheel asks 1.5 cm/s extra rolling, closed in ~0.7 s,
    # well below the wheel loop's ~10 rad/s bandwidth (controller.wheel), so it never fights it.
    k_p: float = 1.5
    # s: the stance target p_hat is re-measured at each touch-down (Eq. 5.30); while only driving there
    # is none, so it relaxes towards the measured foot with this time constant: a leg that bends by
    # 1.3 cm/s settles at 1.3 cm, not a growing error; a stuck wheel (0.5 m/s) or a push (~0.5 m/s)
    # is far faster than this and counts in full.
    anchor_time_constant: float = 1.0
    # m, z_apex^gait of Eq. 5.38 (the gait's swing height at utility 0): above the 6 cm step of
    # Figure 6.5 with margin for the wheel's round front; at utility 0.5 it is the footstep planner's 6 cm.
    swing_height: float = 0.12
    # s, T_minimum of Eq. 5.40: the cycle never gets shorter. The MPC's horizon is one cycle; with
    # 0.25 s (and the prose rule, T = T_minimum while driving) drive_only slid sideways over its wheels
    # and fell after 9 s (measured), with trot's own 0.4 s it drives straight. So trot keeps 0.4 s,
    # walk (0.8 s) runs between 0.4 and 0.8 s.
    period_min: float = 0.4
    # Eq. 5.40's direction (driving_assistant.py): "prose", the thesis's text (T = (1 - mean u) T^gait:
    # high utility, high frequency; a low utility steps at the gait's own period); "printed", the
    # equation as printed (T = mean(u) T^gait).
    period_rule: str = "prose"
    # Adds the commanded yaw rate's differential rolling to the stance wheels (driving_assistant.py):
    # the wheels then turn the robot instead of resisting the turn.
    turn_feedforward: bool = True
    # s: a leg whose swing of Eq. 5.39 would last less than this stays in contact (no swing at all):
    # a wheel cannot be lifted and placed in less (a 60 ms swing of 6 mm is chatter, not a step).
    min_swing_s: float = 0.06
    # m/s: above this commanded stepping speed the plain gait runs (walking needs its swings); below
    # it the command is driving, the input modifier's filter tail of a stopped step command included.
    step_threshold: float = 0.05

    def check(self) -> list[tuple[str, str]]:
        out = _ranges(self, {"sigma_x": (0.001, 1.0), "sigma_y": (0.001, 1.0),
                             "filter_time_constant": (0.001, 10.0), "k_p": (0.0, 50.0),
                             "anchor_time_constant": (0.01, 1000.0), "swing_height": (0.0, 0.3),
                             "period_min": (0.05, 2.0), "min_swing_s": (0.0, 1.0),
                             "step_threshold": (0.0, 10.0)})
        if not self.sigma_x > self.sigma_y:
            out.append(("sigma_x", "must be > sigma_y (a wheel rolls along x, it cannot slide along y: Figure 5.7)"))
        if self.period_rule not in ("prose", "printed"):
            out.append(("period_rule", "must be prose or printed (Eq. 5.40, see driving_assistant.py)"))
        return out
