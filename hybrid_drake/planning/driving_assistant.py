"""Driving assistant (thesis 5.3): leg utility from the filtered foot error (Eq. 5.35, 5.36), the
stance-leg correction along the rolling direction (Eq. 5.37) and the dynamic swing height, phase
fractions and gait period (Eq. 5.38-5.40), as numpy functions and the LeafSystem `DrivingAssistant`.

Stance target (p_cmd^i of Eq. 5.35). Eq. 5.35 compares where the plan wants the foot relative to
the body, R (p_cmd^i - p), with where it is, p_cur^i: the "desired robot kinematics". The footstep
planner's stance command follows the measured wheel every tick (footstep_system.py: the MPC's moment
arms), so against it the error would be zero by construction, and its P_ref is relative to the body
*command*, which Eq. 5.9 lets lie up to 15 cm from the body. The assistant therefore keeps its own
p_1^i as Eq. 5.29/5.30 define a contact foot: p_hat^i, the foot relative to the measured shoulder
(p + R p_sh, R frame), taken at touch-down (at start for pure driving) and moved by -v_g dt while in
contact; its target is p + R p_sh + p_hat^i. So the error is how far the leg has been bent from that
stance: a stuck wheel (the body drives on, the wheel stays: x), a push (the body moves sideways over
wheels that cannot roll sideways: y), a yaw torque or a turn (the shoulders turn about the body over
the wheels: y at the front and hind legs). Driving itself moves body and wheels together and costs
nothing, also while the body lags or leads its command (the wheels and the MPC own that). p_hat
relaxes towards the measured foot with anchor_time_constant, so a slow drift is not a disturbance.

Swinging legs: their utility is held from lift-off to touch-down (the swing's height and length
were chosen at lift-off; lowering the apex halfway over an obstacle would defeat the swing), and
their filter input is zero, so the error a swing fixed fades while it flies.

Turning (turn_feedforward): Eq. 5.32 rolls every stance wheel at v_d, so a commanded yaw rate has
to be forced through the wheels' grip or stepped. With the option the assistant adds to its
stance-leg velocity (Eq. 5.37's output) the rolling speed the turn asks of each wheel, the body-x
part of omega x (R p_sh): the outer wheels roll faster, the inner ones slower (skid steering). What
the wheels cannot do, the lateral slide of the front and hind wheels, still bends the legs and is
stepped (thesis 5.3: slow turns with small swings).

While a stepping velocity is commanded (above step_threshold) the assistant hands the plain gait
through (the table's phases and period, the footstep planner's swing height, no correction): walking
needs its swings whatever the utility (thesis 5.3: stepping commands "force the robot to step").

Eq. 5.40: as printed, T = mean(u) T^gait (>= T_minimum), the period shortens as the utility falls.
The thesis's prose says three times the opposite: 5.3.2 "the gait frequency is increased ... according
to the average utility", 6 "the leg utilities immediately decrease, so the driving assistant responds
by allowing a lower gait frequency", Figure 6.3 "while driving ... a high gait frequency with the swing
heights and durations near 0". AssistantConfig.period_rule picks one: "prose" (the default),
T = (1 - mean(u)) T^gait (>= T_minimum), so a pushed robot steps at the gait's own rhythm (walk: 0.8 s,
0.2 s swings) instead of T_minimum's (0.1 s swings of a 12 cm apex); "printed" is the equation as it
stands. With trot's 0.4 s = T_minimum (AssistantConfig) both give 0.4 s. At utility 1 no leg swings
(Eq. 5.39), so the period then only sets the MPC's horizon step.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.locomotion_config import AssistantConfig, PlannerConfig
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import ESTIMATE_SIZE, POSITION, RPY
from hybrid_drake.model.kinematics import LegGeometry
from hybrid_drake.model.plan_ports import BodyPlan
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.assistant_kernels import assistant_tick_k, pack_assistant_config, warm_up_assistant
from hybrid_drake.planning.contact_planner import gait_target
from hybrid_drake.planning.footstep_kernels import pack_leg_geometry
from hybrid_drake.planning.footstep_planner import shoulders
from hybrid_drake.planning.footstep_system import ASSISTANT_SIZE, measured_feet
from hybrid_drake.planning.gait_kernels import pack_gait_config, pack_gaits

ASSISTANT_GAIT_SIZE = 5  # gait period T, then the stance fraction phi_c per leg (Eq. 5.39, 5.40)
# Logged: utility (4), z_apex (4), contact phase phi_c (4), swing phase phi_cbar (4), period T.
ASSISTANT_LOG_SIZE = 17
# State: started, p_hat (4, 3) R, filtered error (4, 3) B, held utility (4), last contact (4).
_STARTED, _ANCHOR, _ERR, _U, _CONTACT = 0, slice(1, 13), slice(13, 25), slice(25, 29), slice(29, 33)
_STATE_SIZE = 33


def low_pass(prev: np.ndarray, x: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """f of Eq. 5.35: first-order low-pass, exact for x held over dt (time constant tau, s)."""
    alpha = 1.0 - np.exp(-dt / tau)
    return prev + alpha * (x - prev)


def foot_error(rpy: np.ndarray, target_g: np.ndarray, feet_g: np.ndarray) -> np.ndarray:
    """Unfiltered Eq. 5.35, (4, 3) in B: R (p_cmd^i - p) - p_cur^i = R (p_cmd^i - p_foot^i), with R from G to B
    and p_cur^i = R (p_foot^i - p) the measured foot in B."""
    return (np.asarray(target_g) - np.asarray(feet_g)) @ rotation_rpy(rpy)  # rows: v_B = R_BG^T v_G


def leg_utility(x_e: np.ndarray, y_e: np.ndarray, sigma_x: float, sigma_y: float) -> np.ndarray:
    """Eq. 5.36: u = exp(-x_e^2 / (2 sigma_x^2) - y_e^2 / (2 sigma_y^2)), x along the rolling direction."""
    return np.exp(-np.square(x_e) / (2.0 * sigma_x**2) - np.square(y_e) / (2.0 * sigma_y**2))


def stance_correction(err_b: np.ndarray, rpy: np.ndarray, k_p: float) -> np.ndarray:
    """Eq. 5.37, (4, 3) in G: p_dot_assistant = [k_p, 0, 0] (.) p_error in B, rotated into G for Eq. 5.32."""
    v_b = np.zeros_like(err_b)
    v_b[:, 0] = k_p * err_b[:, 0]
    return v_b @ rotation_rpy(rpy).T


def turn_rolling(rpy: np.ndarray, p_sh: np.ndarray, yaw_rate: float) -> np.ndarray:
    """(4, 3) in G: the extra rolling speed each stance wheel needs for the commanded yaw rate, the
    body-x part of omega x (R p_sh) (a wheel can only roll along its x; module docstring)."""
    rot = rotation_rpy(rpy)
    v_g = np.cross(np.array([0.0, 0.0, yaw_rate]), p_sh @ rot.T)
    v_b = v_g @ rot
    v_b[:, 1:] = 0.0
    return v_b @ rot.T


def swing_heights(u: np.ndarray, z_gait: float) -> np.ndarray:
    """Eq. 5.38: z_apex^i = z_apex^gait (1 - u^i)."""
    return z_gait * (1.0 - np.asarray(u))


def phase_fractions(u: np.ndarray, stance_gait: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 5.39: (phi_c, phi_cbar) per leg, phi_c = phi_c^gait + phi_cbar^gait u, phi_cbar = phi_cbar^gait (1 - u)."""
    swing_gait = 1.0 - np.asarray(stance_gait)
    return stance_gait + swing_gait * u, swing_gait * (1.0 - np.asarray(u))


def gait_period(u: np.ndarray, period_gait: float, period_min: float, rule: str = "prose") -> float:
    """Eq. 5.40, at least T_minimum: "printed" T = (sum u^i / 4) T^gait; "prose" T = (1 - sum u^i / 4) T^gait,
    the frequency rising with the utility as the thesis's text has it (module docstring)."""
    mean = float(np.mean(u))
    return float(max((mean if rule == "printed" else 1.0 - mean) * period_gait, period_min))


def dynamic_gait(cfg: AssistantConfig, u: np.ndarray, stance_gait: np.ndarray,
                 period_gait: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(phi_c, phi_cbar, T) of Eq. 5.39-5.40; a swing shorter than cfg.min_swing_s becomes full contact."""
    period = gait_period(u, period_gait, cfg.period_min, cfg.period_rule)
    stance, swing = phase_fractions(u, stance_gait)
    none = swing * period < cfg.min_swing_s
    return np.where(none, 1.0, stance), np.where(none, 0.0, swing), period


def assistant_tick(cfg: AssistantConfig, planner_cfg: PlannerConfig, geom: LegGeometry, state: np.ndarray,
                   estimate: np.ndarray, q_legs: np.ndarray, plan_vec: np.ndarray, command: np.ndarray, n: int,
                   dt: float, plain_swing_height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One tick: (new state, assistant_command (16), assistant_gait (5), log (17)) from the previous state.
    plain_swing_height (m): the footstep planner's own z_apex, handed through while stepping."""
    plan = BodyPlan.unpack(plan_vec, n)
    c = ModifiedCommand(np.nan_to_num(command))
    rpy = estimate[RPY]
    feet = measured_feet(geom, estimate, q_legs)
    s = state.copy()
    now_c = plan.contact > 0.5
    sh = estimate[POSITION] + shoulders(geom) @ rotation_rpy(rpy).T  # the measured shoulders, G
    rel = feet - sh
    if s[_STARTED] < 0.5:
        s[_STARTED], s[_ANCHOR], s[_ERR], s[_U] = 1.0, rel.ravel(), 0.0, 1.0
        prev_c = now_c
    else:
        prev_c = s[_CONTACT] > 0.5
    stance = (prev_c & now_c)[:, None]
    # Eq. 5.30 in R: a contact foot moves by -v_g dt; relaxed towards the measured one (module docstring).
    relax = 1.0 - np.exp(-dt / cfg.anchor_time_constant)
    p_hat = s[_ANCHOR].reshape(4, 3)
    p_hat = np.where(stance, p_hat - plan.v_step * dt + relax * (rel - p_hat), rel)
    raw = np.where(stance, foot_error(rpy, sh + p_hat, feet), 0.0)
    err = low_pass(s[_ERR].reshape(4, 3), raw, dt, cfg.filter_time_constant)
    u = np.where(now_c, leg_utility(err[:, 0], err[:, 1], cfg.sigma_x, cfg.sigma_y), s[_U])
    target = gait_target(planner_cfg, c.gait, c.gait_character)
    phi_c, phi_s, period = dynamic_gait(cfg, u, target[4:8], float(target[8]))
    z_apex = swing_heights(u, cfg.swing_height)
    v_assist = stance_correction(err, rpy, cfg.k_p)
    if cfg.turn_feedforward:
        v_assist = v_assist + turn_rolling(rpy, shoulders(geom), c.v_yaw)
    v_assist = np.where(now_c[:, None], v_assist, 0.0)
    if np.hypot(c.v_step_x, c.v_step_y) > cfg.step_threshold:  # stepping: the plain gait (module docstring)
        phi_c, phi_s, period = target[4:8], 1.0 - target[4:8], float(target[8])
        z_apex, v_assist = np.full(4, plain_swing_height), np.zeros((4, 3))
    s[_ANCHOR], s[_ERR], s[_U], s[_CONTACT] = p_hat.ravel(), err.ravel(), u, now_c
    command_out = np.concatenate([z_apex, v_assist.ravel()])
    return s, command_out, np.concatenate([[period], phi_c]), np.concatenate([u, z_apex, phi_c, phi_s, [period]])


class DrivingAssistant(LeafSystem):
    """Thesis 5.3 at the planner rate.

    Input ports:
      estimated_state (EstimatedState layout): body pose for Eq. 5.35 and the measured feet.
      leg_joint_position (12): the encoders, for the measured feet (Eq. 4.4, footstep_system.measured_feet).
      body_plan (BodyPlan.size(N)): contact now and v_g (the stance target, Eq. 5.30).
      modified_command (ModifiedCommand layout): the gait and its dynamic character (phi^gait, T^gait).
    Output ports (state outputs, written by the periodic update):
      assistant_command (16): z_apex per leg (Eq. 5.38), then p_dot_assistant (4, 3) in G (Eq. 5.37),
        for FootstepPlanner's input of that name.
      assistant_gait (5): gait period T (Eq. 5.40), then the stance fraction phi_c per leg (Eq. 5.39),
        for TrajectoryContactPlanner's input of that name.
      assistant_log (17): utilities, swing heights, phi_c, phi_cbar (4 each) and T, for logs and plots.
    State (Context only): stance targets p_hat, the low-pass filter state, held utilities, last contact.
    The tick runs as the kernel assistant_kernels.assistant_tick_k, `assistant_tick`'s arithmetic.
    """

    def __init__(self, cfg: AssistantConfig, planner_cfg: PlannerConfig, geom: LegGeometry, horizon_steps: int,
                 rate_hz: float, offset_s: float = 0.0, plain_swing_height: float = 0.06):
        super().__init__()
        self._cfg, self._pcfg, self._geom, self._plain_z = cfg, planner_cfg, geom, float(plain_swing_height)
        self._n, self._dt = int(horizon_steps), 1.0 / rate_hz
        # The kernel's arguments, packed once (issue 10).
        self._k_args = (pack_assistant_config(cfg), pack_gait_config(planner_cfg), pack_gaits(),
                        pack_leg_geometry(geom), float(geom.r), float(geom.b_end),
                        np.ascontiguousarray(shoulders(geom), dtype=float))
        warm_up_assistant(*self._k_args, self._n)
        self._est = self.DeclareVectorInputPort("estimated_state", ESTIMATE_SIZE)
        self._q_legs = self.DeclareVectorInputPort("leg_joint_position", 12)
        self._plan = self.DeclareVectorInputPort("body_plan", BodyPlan.size(self._n))
        self._cmd = self.DeclareVectorInputPort("modified_command", MODIFIED_COMMAND_SIZE)
        self._state = self.DeclareDiscreteState(_STATE_SIZE)
        # Until the first tick: utility 1 (no swing, no correction) with the stand gait's period.
        stand = gait_target(planner_cfg, -1.0, 0.5)
        self._command = self.DeclareDiscreteState(np.zeros(ASSISTANT_SIZE))
        self._gait = self.DeclareDiscreteState(np.concatenate([[stand[8]], np.ones(4)]))
        self._log = self.DeclareDiscreteState(np.concatenate([np.ones(4), np.zeros(4), np.ones(4), np.zeros(4),
                                                              [stand[8]]]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, offset_s, self._update)
        self.DeclareStateOutputPort("assistant_command", self._command)
        self.DeclareStateOutputPort("assistant_gait", self._gait)
        self.DeclareStateOutputPort("assistant_log", self._log)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        est, q = self._est.Eval(context), self._q_legs.Eval(context)
        if not (np.all(np.isfinite(est)) and np.all(np.isfinite(q))):
            return  # a sensor fault: hold the last outputs (the arbiter handles the fault)
        new, command, gait, log = assistant_tick_k(*self._k_args, context.get_discrete_state(self._state).get_value(),
                                                   est, q, self._plan.Eval(context), self._cmd.Eval(context), self._n,
                                                   self._dt, self._plain_z)
        discrete_state.set_value(self._state, new)
        discrete_state.set_value(self._command, command)
        discrete_state.set_value(self._gait, gait)
        discrete_state.set_value(self._log, log)
