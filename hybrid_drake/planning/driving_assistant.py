"""Driving assistant (thesis 5.3): leg utility from the filtered foot error (Eq. 5.35, 5.36), the
stance-leg correction along the rolling direction (Eq. 5.37) and the dynamic swing height, phase
fractions and gait period (Eq. 5.38-5.40): one tick is the compiled kernel `assistant_tick` (model/jit.py,
its equations as the small kernels beside it), run by the LeafSystem `DrivingAssistant`.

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

import math
from enum import IntEnum

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.locomotion_config import AssistantConfig, PlannerConfig
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import ESTIMATE_SIZE, EstimatedState
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.kinematics import LegGeometry
from hybrid_drake.model.layout import field_indices
from hybrid_drake.model.plan_ports import (
    A_V_ASSIST,
    A_Z_APEX,
    ASSISTANT_SIZE,
    P_CONTACT,
    P_V_STEP,
    PLAN_STEP,
    BodyPlan,
)
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.contact_planner import (
    ASSISTANT_GAIT_SIZE,
    AssistantGait,
    GaitTarget,
    finite_or_zero,
    gait_target,
    pack_gait_config,
    pack_gaits,
)
from hybrid_drake.planning.footstep_kernels import (
    pack_leg_geometry,
    rotate_rows,
    shoulders,
    touchdown_points,
)

M = field_indices(ModifiedCommand)
E = field_indices(EstimatedState)
T = GaitTarget
# Logged: utility (4), z_apex (4), contact phase phi_c (4), swing phase phi_cbar (4), period T.
AssistantLog = IntEnum("AssistantLog", {"utility": 0, "z_apex": 4, "phi_c": 8, "phi_cbar": 12, "period": 16})
ASSISTANT_LOG_SIZE = 17
# State: started, p_hat (4, 3) R, filtered error (4, 3) B, held utility (4), last contact (4).
AssistantState = IntEnum("AssistantState", {"started": 0, "anchor": 1, "error": 13, "utility": 25, "contact": 29})
STATE_SIZE = 33
# pack_assistant_config's layout.
AssistantParam = IntEnum("AssistantParam", [
    "sigma_x", "sigma_y", "filter_time_constant", "k_p", "anchor_time_constant", "swing_height", "period_min",
    "printed", "turn_feedforward", "min_swing_s", "step_threshold"], start=0)
A, L, S = AssistantParam, AssistantLog, AssistantState
assert E.roll + 2 == E.yaw


def pack_assistant_config(cfg: AssistantConfig) -> np.ndarray:
    """The config in AssistantParam's order (period_rule and turn_feedforward as 1/0)."""
    return np.array([cfg.sigma_x, cfg.sigma_y, cfg.filter_time_constant, cfg.k_p, cfg.anchor_time_constant,
                     cfg.swing_height, cfg.period_min, 1.0 if cfg.period_rule == "printed" else 0.0,
                     1.0 if cfg.turn_feedforward else 0.0, cfg.min_swing_s, cfg.step_threshold], dtype=float)


@kernel
def low_pass_gain(dt: float, tau: float) -> float:
    """alpha of f in Eq. 5.35, y_k = y_{k-1} + alpha (x_k - y_{k-1}): the first-order low-pass with time
    constant tau, exact for x held over dt."""
    return 1.0 - math.exp(-dt / tau)


@kernel
def leg_utility(x_e: float, y_e: float, sigma_x: float, sigma_y: float) -> float:
    """Eq. 5.36: u = exp(-x_e^2 / (2 sigma_x^2) - y_e^2 / (2 sigma_y^2)), x along the rolling direction."""
    return math.exp(-x_e ** 2 / (2.0 * sigma_x ** 2) - y_e ** 2 / (2.0 * sigma_y ** 2))


@kernel
def stance_velocity(x_e: float, rot: np.ndarray, k_p: float, yaw_rate: float, r_sh: np.ndarray,
                    turn: bool) -> np.ndarray:
    """Eq. 5.37 in G for one stance leg: [k_p, 0, 0] (.) p_error in B, rotated by rot (B to G). With
    turn (turn_feedforward), plus the body-x part of omega x (R p_sh), r_sh = R p_sh: the rolling
    speed the commanded yaw rate asks of the wheel (a wheel can only roll along its x)."""
    out = np.empty(3)
    x_b = k_p * x_e
    if turn:
        vx, vy = -yaw_rate * r_sh[1], yaw_rate * r_sh[0]
        x_turn = vx * rot[0, 0] + vy * rot[1, 0]
        for k in range(3):
            out[k] = x_b * rot[k, 0] + x_turn * rot[k, 0]
    else:
        for k in range(3):
            out[k] = x_b * rot[k, 0]
    return out


@kernel
def phase_fractions(u: float, stance_gait: float) -> tuple[float, float]:
    """Eq. 5.39: (phi_c, phi_cbar), phi_c = phi_c^gait + phi_cbar^gait u, phi_cbar = phi_cbar^gait (1 - u)."""
    swing_gait = 1.0 - stance_gait
    return stance_gait + swing_gait * u, swing_gait * (1.0 - u)


@kernel
def gait_period(mean_u: float, period_gait: float, period_min: float, printed: bool) -> float:
    """Eq. 5.40, at least T_minimum: printed T = (sum u^i / 4) T^gait; else ("prose") T = (1 - sum u^i / 4)
    T^gait, the frequency rising with the utility as the thesis's text has it (module docstring)."""
    return max((mean_u if printed else 1.0 - mean_u) * period_gait, period_min)


@kernel
def assistant_tick(ac: np.ndarray, gc: np.ndarray, gaits: np.ndarray, legs: np.ndarray, r: float, b_end: float,
                   p_sh: np.ndarray, state: np.ndarray, est: np.ndarray, q: np.ndarray, plan: np.ndarray,
                   command: np.ndarray, n: int, dt: float,
                   plain_z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One tick: (new state, assistant_command (16), assistant_gait (5), log (17)) from the previous state
    (AssistantState), the estimate, the encoders q, the packed BodyPlan and the modified command.
    ac: pack_assistant_config; gc, gaits: contact_planner's packed config and table; legs, r, b_end: the
    leg geometry (footstep_kernels.pack_leg_geometry); p_sh: the shoulders in B (4, 3);
    plain_z (m): the footstep planner's own z_apex, handed through while stepping.

    Eq. 5.35's error of each stance leg against its anchor p_hat (module docstring), low-passed; Eq. 5.36's
    utility (held while the leg swings); Eq. 5.37's stance velocity; Eq. 5.38-5.40 from the gait the
    command asks for (a swing shorter than min_swing_s becomes full contact), or the plain gait while
    stepping.
    """
    tail = PLAN_STEP * n  # the packed BodyPlan's fields at tail + P_*
    v_step = plan[tail + P_V_STEP:tail + P_V_STEP + 3]
    rot = rotation_rpy(est[E.roll:E.roll + 3])
    feet = touchdown_points(legs, r, b_end, est, q)
    rsh = rotate_rows(p_sh, rot)
    s = state.copy()
    started = not state[S.started] < 0.5
    if not started:
        s[S.started] = 1.0
    relax = 1.0 - math.exp(-dt / ac[A.anchor_time_constant])
    alpha = low_pass_gain(dt, ac[A.filter_time_constant])
    v_yaw = finite_or_zero(command[M.v_yaw])
    err, u, now_c = np.empty((4, 3)), np.empty(4), np.empty(4, dtype=np.bool_)
    v_assist = np.zeros((4, 3))
    sh, rel, p_hat, raw, d = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for i in range(4):
        now_c[i] = plan[tail + P_CONTACT + i] > 0.5
        for j in range(3):
            sh[j] = est[E.x + j] + rsh[i, j]  # the measured shoulder, G
            rel[j] = feet[i, j] - sh[j]
        if not started:
            for j in range(3):
                s[S.anchor + 3 * i + j], s[S.error + 3 * i + j] = rel[j], 0.0
            s[S.utility + i] = 1.0
        prev_c = now_c[i] if not started else s[S.contact + i] > 0.5
        stance = prev_c and now_c[i]
        # Eq. 5.30 in R: a contact foot moves by -v_g dt; relaxed towards the measured one.
        for j in range(3):
            a = s[S.anchor + 3 * i + j]
            p_hat[j] = a - v_step[j] * dt + relax * (rel[j] - a) if stance else rel[j]
            d[j] = sh[j] + p_hat[j] - feet[i, j]
        for k in range(3):  # Eq. 5.35 in B, R (p_cmd - p_foot) = (p_cmd - p_foot) as a row times rot, filtered
            raw[k] = d[0] * rot[0, k] + d[1] * rot[1, k] + d[2] * rot[2, k] if stance else 0.0
            prev = s[S.error + 3 * i + k]
            err[i, k] = prev + alpha * (raw[k] - prev)
            s[S.anchor + 3 * i + k] = p_hat[k]
            s[S.error + 3 * i + k] = err[i, k]
        u[i] = leg_utility(err[i, 0], err[i, 1], ac[A.sigma_x], ac[A.sigma_y]) if now_c[i] else s[S.utility + i]
        s[S.utility + i] = u[i]
        s[S.contact + i] = 1.0 if now_c[i] else 0.0
        if now_c[i]:
            v_assist[i] = stance_velocity(err[i, 0], rot, ac[A.k_p], v_yaw, rsh[i], ac[A.turn_feedforward] > 0.5)
    target = gait_target(gc, gaits, finite_or_zero(command[M.gait]), finite_or_zero(command[M.gait_character]))
    mean = (u[0] + u[1] + u[2] + u[3]) / 4.0
    period = gait_period(mean, target[T.period], ac[A.period_min], ac[A.printed] > 0.5)
    phi_c, phi_s, z_apex = np.empty(4), np.empty(4), np.empty(4)
    for i in range(4):
        phi_c[i], phi_s[i] = phase_fractions(u[i], target[T.stance + i])
        if phi_s[i] * period < ac[A.min_swing_s]:
            phi_c[i], phi_s[i] = 1.0, 0.0
        z_apex[i] = ac[A.swing_height] * (1.0 - u[i])  # Eq. 5.38: z_apex^gait (1 - u^i)
    if math.hypot(finite_or_zero(command[M.v_step_x]), finite_or_zero(command[M.v_step_y])) > ac[A.step_threshold]:
        for i in range(4):  # stepping: the plain gait (module docstring)
            phi_c[i], phi_s[i], z_apex[i] = target[T.stance + i], 1.0 - target[T.stance + i], plain_z
        period = target[T.period]
        v_assist[:, :] = 0.0
    command_out = np.empty(ASSISTANT_SIZE)
    command_out[A_Z_APEX:A_Z_APEX + 4] = z_apex
    command_out[A_V_ASSIST:A_V_ASSIST + 12] = v_assist.ravel()
    gait = np.empty(ASSISTANT_GAIT_SIZE)
    gait[AssistantGait.period] = period
    gait[AssistantGait.stance:AssistantGait.stance + 4] = phi_c
    log = np.empty(ASSISTANT_LOG_SIZE)
    log[L.utility:L.utility + 4], log[L.z_apex:L.z_apex + 4] = u, z_apex
    log[L.phi_c:L.phi_c + 4], log[L.phi_cbar:L.phi_cbar + 4], log[L.period] = phi_c, phi_s, period
    return s, command_out, gait, log


class DrivingAssistant(LeafSystem):
    """Thesis 5.3 at the planner rate.

    Input ports:
      estimated_state (EstimatedState layout): body pose for Eq. 5.35 and the measured feet.
      leg_joint_position (12): the encoders, for the measured feet (Eq. 4.4, footstep_kernels.touchdown_points).
      body_plan (BodyPlan.size(N)): contact now and v_g (the stance target, Eq. 5.30).
      modified_command (ModifiedCommand layout): the gait and its dynamic character (phi^gait, T^gait).
    Output ports (state outputs, written by the periodic update):
      assistant_command (16, footstep_kernels.A_*): z_apex per leg (Eq. 5.38), then p_dot_assistant (4, 3) in G
        (Eq. 5.37), for FootstepPlanner's input of that name.
      assistant_gait (5, contact_planner.AssistantGait): gait period T (Eq. 5.40), then the stance fraction
        phi_c per leg (Eq. 5.39), for TrajectoryContactPlanner's input of that name.
      assistant_log (17, AssistantLog): utilities, swing heights, phi_c, phi_cbar (4 each) and T.
    State (Context only): stance targets p_hat, the low-pass filter state, held utilities, last contact.
    The tick runs as the kernel `assistant_tick`.
    """

    def __init__(self, cfg: AssistantConfig, planner_cfg: PlannerConfig, geom: LegGeometry, horizon_steps: int,
                 rate_hz: float, offset_s: float = 0.0, plain_swing_height: float = 0.06):
        super().__init__()
        self._cfg, self._pcfg, self._geom, self._plain_z = cfg, planner_cfg, geom, float(plain_swing_height)
        self._n, self._dt = int(horizon_steps), 1.0 / rate_hz
        # The kernel's arguments, packed once (issue 10).
        gc, gaits = pack_gait_config(planner_cfg), pack_gaits()
        self._k_args = (pack_assistant_config(cfg), gc, gaits, pack_leg_geometry(geom), float(geom.r),
                        float(geom.b_end), np.ascontiguousarray(shoulders(geom), dtype=float))
        frozen = np.zeros(STATE_SIZE)
        frozen.flags.writeable = False  # the state as Drake's get_value() hands it over
        warm_up((assistant_tick, (*self._k_args, frozen, np.zeros(ESTIMATE_SIZE), np.zeros(12),
                                  np.zeros(BodyPlan.size(self._n)), np.zeros(MODIFIED_COMMAND_SIZE), self._n, self._dt,
                                  self._plain_z)))
        self._est = self.DeclareVectorInputPort("estimated_state", ESTIMATE_SIZE)
        self._q_legs = self.DeclareVectorInputPort("leg_joint_position", 12)
        self._plan = self.DeclareVectorInputPort("body_plan", BodyPlan.size(self._n))
        self._cmd = self.DeclareVectorInputPort("modified_command", MODIFIED_COMMAND_SIZE)
        self._state = self.DeclareDiscreteState(STATE_SIZE)
        # Until the first tick: utility 1 (no swing, no correction) with the stand gait's period.
        stand_period = gait_target(gc, gaits, -1.0, 0.5)[T.period]
        self._command = self.DeclareDiscreteState(np.zeros(ASSISTANT_SIZE))
        self._gait = self.DeclareDiscreteState(np.concatenate([[stand_period], np.ones(4)]))
        self._log = self.DeclareDiscreteState(np.concatenate([np.ones(4), np.zeros(4), np.ones(4), np.zeros(4),
                                                              [stand_period]]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, offset_s, self._update)
        self.DeclareStateOutputPort("assistant_command", self._command)
        self.DeclareStateOutputPort("assistant_gait", self._gait)
        self.DeclareStateOutputPort("assistant_log", self._log)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        est, q = self._est.Eval(context), self._q_legs.Eval(context)
        if not (np.all(np.isfinite(est)) and np.all(np.isfinite(q))):
            return  # a sensor fault: hold the last outputs (the arbiter handles the fault)
        new, command, gait, log = assistant_tick(*self._k_args, context.get_discrete_state(self._state).get_value(),
                                                 est, q, self._plan.Eval(context), self._cmd.Eval(context), self._n,
                                                 self._dt, self._plain_z)
        discrete_state.set_value(self._state, new)
        discrete_state.set_value(self._command, command)
        discrete_state.set_value(self._gait, gait)
        discrete_state.set_value(self._log, log)
