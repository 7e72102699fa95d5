"""Typed configuration of the driving-jumping behaviour (thesis 5.1.2, 5.1.3, 5.2.3) and of the
terrain-triggered jump (issue #12): `controller.jump`. The thesis configures t_acc, t_tilt,
theta_tilt and k_J by hand and gives no numbers; the values below were found in simulation
(scenarios/jump_while_driving.yaml) as each comment says. check() uses `not lo <= v <= hi`, so NaN
fails."""

from __future__ import annotations

from dataclasses import dataclass, field

from hybrid_drake.config.locomotion_config import _ranges


@dataclass
class JumpConfig:
    """Driving-jumping (5.1.2-5.1.3, 5.2.3) and its trigger."""

    # s, T_J = N dt: the jump plan's length; dt = T_J / N is held constant and the horizon shrinks
    # (5.1.2). 0.32 s: t_acc and the climb to the apex of a 0.15 m jump (1.2 m/s take-off: 0.12 s).
    duration_s: float = 0.32
    t_acc: float = 0.2  # s, acceleration phase of Eq. 5.21: 0.2 s lets the legs extend ~10 cm from the crouch
    # s, the back tilt is reached at t_tilt < t_acc (5.1.2); 60 % of t_acc leaves the hind legs
    # 80 ms alone on the ground to pitch the body forward again before the flight.
    t_tilt: float = 0.1
    # rad, theta_J^tilt, pitch at t_tilt (negative: nose up, Eq. 4.1's pitch about y). -0.06 rad
    # (3.4 deg) lifts the front wheels ~1.2 cm more than the hind ones; -0.12 with the hind legs
    # alone for 80 ms left the body pitching forward at ~70 deg/s into the flight (20 deg at landing).
    theta_tilt: float = -0.06
    # -, k_J of Eq. 5.16. With h_J^cmd read as the height at t_acc that gives the apex h_J
    # (jump_planner.acceleration_target), k_J = 1 is the even acceleration; below 1 the law lags and,
    # re-solved every tick, ends in a saturated push (0.55: apex 0.2 m for h_J 0.15, body pitching).
    k_j: float = 1.0
    a_max: float = 30.0  # m/s^2, bound on a_J (4 legs x f_max 150 N / 12.5 kg - g = 38 m/s^2)
    # s, t_c^front and t_c^hind (5.1.3): the thesis starts from t_tilt and t_acc, then adjusts;
    # t_c^front <= t_c^hind. Front at t_tilt (0.1 s) left the hind legs 100 ms alone: they pitched the
    # body ~70 deg/s nose-down into the flight; 20 ms alone keeps the landing within 3 deg.
    contact_front_s: float = 0.18
    contact_hind_s: float = 0.2
    # m, the jump's default pose is this much lower (5.1.2: longer acceleration), reached at rate_lower.
    lower_height: float = 0.05
    lower_rate: float = 0.3  # m/s, p_dot_max while crouching: 5 cm in 0.17 s (the thesis: prefer a high rate)
    # m, p_planner of Eq. 5.34 for the flight (5.2.3: the highest ground clearance): the wheels are
    # pulled up by this much relative to the shoulder at lift-off, in a cubic over the swing.
    swing_target: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.08])
    # s: after T_J the wheels stretch from the tuck back to their lift-off length in this time
    # (before the touch-down, so the legs have their stroke to take the landing).
    land_s: float = 0.1
    # s: the hind legs start stretching this much after the front ones (they cross the obstacle
    # last, ~0.25 s after the front wheels at 1.5 m/s).
    land_hind_delay_s: float = 0.0
    land_timeout_s: float = 0.5  # s, longest wait for a touch-down after T_J (then contact is assumed)
    # m/s: a rise of the vertical velocity above free fall within one planner tick that counts as a
    # touch-down (12.5 ms of free fall changes it by 0.12 m/s; an impact by ~1 m/s).
    touchdown_dv: float = 0.3
    # s, switching delay after the plan (5.1.2): all legs planned in contact, the jump's WBIC gains,
    # then back to driving-stepping.
    settle_s: float = 0.4
    # Trigger (issue #12). m: highest obstacle the wheels take by driving/stepping (driving assistant).
    trigger_min_height: float = 0.04
    trigger_max_height: float = 0.16  # m, highest obstacle a jump is attempted over
    # m, h_J = obstacle height x this + margin (the wheel must rise above it, and the legs' tuck helps).
    trigger_height_gain: float = 1.0
    trigger_height_margin: float = 0.1
    h_min: float = 0.1  # m, h_J bounds of the trigger
    h_max: float = 0.2
    # The JumpTrigger may start jumps (a timeline `behavior: jump` always can); off by default so the
    # driving-assistant scenarios with boxes (stuck_wheel) keep testing the assistant; on, the
    # simulation adds the TerrainSensor.
    trigger: bool = False
    # The terrain profile's layout (sim/terrain_sensor.py fills it, planning/jump_trigger.py reads it):
    # heights at profile_start + k profile_resolution ahead of the body along its heading.
    profile_start: float = 0.1  # m
    profile_resolution: float = 0.02  # m: a 10 cm box is 5 samples deep
    profile_samples: int = 100  # 2 m of range: 1.3 s ahead at 1.5 m/s
    trigger_cooldown_s: float = 1.0  # s, no new request this soon after one
    # m, an obstacle without an end (a step): its "middle" this far past its edge. 0.25 m let the front
    # wheels hit the step face before lifting (jump_onto_step: 44 deg); 0 lifts them 0.2 m before it.
    step_landing_depth: float = 0.0
    # m: the request goes out this much earlier than "apex over the middle"; the front wheels must
    # already be off the ground when they reach the obstacle (jump_over_box: 0 hit its face).
    trigger_lead: float = 0.15

    def check(self) -> list[tuple[str, str]]:
        out = _ranges(self, {"duration_s": (0.1, 2.0), "t_acc": (0.02, 1.0), "t_tilt": (0.0, 1.0),
                             "theta_tilt": (-0.5, 0.5), "k_j": (0.0, 5.0), "a_max": (1.0, 100.0),
                             "contact_front_s": (0.01, 1.0), "contact_hind_s": (0.01, 1.0),
                             "lower_height": (0.0, 0.1), "lower_rate": (0.01, 5.0), "swing_target": (-0.2, 0.2),
                             "settle_s": (0.0, 5.0), "land_s": (0.01, 1.0), "land_timeout_s": (0.0, 2.0),
                             "land_hind_delay_s": (0.0, 1.0),
                             "touchdown_dv": (0.01, 10.0), "trigger_min_height": (0.0, 0.5),
                             "trigger_max_height": (0.0, 0.5), "trigger_height_gain": (0.0, 5.0),
                             "trigger_height_margin": (0.0, 0.3), "h_min": (0.0, 0.5), "h_max": (0.0, 0.5),
                             "profile_start": (0.0, 2.0), "profile_resolution": (0.005, 0.5),
                             "profile_samples": (2, 1000), "trigger_cooldown_s": (0.0, 10.0),
                             "step_landing_depth": (0.0, 2.0), "trigger_lead": (-1.0, 1.0)})
        if not self.t_tilt < self.t_acc:
            out.append(("t_tilt", "must be < t_acc (thesis 5.1.2: the body must tilt forward again)"))
        if not self.t_acc < self.duration_s:
            out.append(("t_acc", "must be < duration_s"))
        if not self.contact_front_s <= self.contact_hind_s < self.duration_s:
            out.append(("contact_front_s", "needs contact_front_s <= contact_hind_s < duration_s (5.1.3)"))
        if len(self.swing_target) != 3:
            out.append(("swing_target", "needs 3 numbers (x, y, z), m"))
        if not self.trigger_min_height <= self.trigger_max_height:
            out.append(("trigger_min_height", "must be <= trigger_max_height"))
        if not self.h_min <= self.h_max:
            out.append(("h_min", "must be <= h_max"))
        return out
