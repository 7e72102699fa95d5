"""Trajectory and contact planner (thesis 5.1.2, 5.1.3) of both behaviours as one planner tick
(`planner_tick`, numpy in / numpy out) and its LeafSystem `TrajectoryContactPlanner`.

Planner state (trajectory_planner.PlannerState, PLANNER_STATE_SIZE numbers, in the Context): started
flag, tracked xy position and heading (Eq. 5.9), the roll/pitch leaky integrals (Eq. 5.10), the ground
height under the wheels planned in contact, the gait state of contact_planner.py, then the jump's: its
phase (JUMP_PHASES), the phase's start time, the newest request time handled, h_J, h_J^cmd (absolute),
the heading and the last vertical velocity.

Driving-jumping (5.1.2, planning/jump_planner.py) runs as three phases after a request (the
command's jump_time changing with behaviour jump, or the jump_request input): `lower` (driving with
all legs in contact while the pose is lowered by jump.lower_height, for a longer acceleration),
`jump` (the jump plan over T_J), `land` (still in flight: the legs stretch back out of the tuck
until a touch-down is seen, `touched_down`), `settle` (the switching delay: all legs in contact, the
pose raised back, the jump's WBIC gains), then driving-stepping again, its track restarted at the
estimate.
Requests during a jump are dropped.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.config.locomotion_config import PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES, MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import CONTACT_POINTS, ESTIMATE_SIZE, EstimatedState, initial_estimate
from hybrid_drake.model.plan_ports import BodyPlan
from hybrid_drake.planning.contact_planner import (
    ASSISTANT_GAIT_SIZE,
    GAIT_STATE_SIZE,
    AssistantGait,
    GaitTarget,
    advance_gait,
    gait_target,
    initial_gait_state,
    pack_gait_config,
    pack_gaits,
    warm_up_gait,
)
from hybrid_drake.planning.jump_planner import (
    GRAVITY,
    JUMP_REQUEST_SIZE,
    JumpRequest,
    acceleration_target,
    jump_plan,
    landing_plan,
)
from hybrid_drake.planning.trajectory_planner import (
    PLANNER_STATE_SIZE,
    PlannerState,
    contact_schedule,
    driving_plan,
    pack_track_config,
    warm_up_planner,
    yaw_to_global,
)

Q = PlannerState
_STARTED, _TRACK, _HEADING, _GROUND = Q.started, slice(Q.track, Q.track + 2), Q.heading, Q.ground
_INTEGRAL, _GAIT = slice(Q.integral, Q.integral + 2), slice(Q.gait, Q.gait + GAIT_STATE_SIZE)
_J_PHASE, _J_T0, _J_SEEN, _J_H, _J_HCMD = Q.jump_phase, Q.jump_t0, Q.jump_seen, Q.jump_h, Q.jump_h_cmd
_J_YAW, _J_VZ = Q.jump_yaw, Q.jump_vz
# The estimate's wheel heights (contact points' z), for the touch-down and the first tick's ground.
_WHEEL_Z = slice(CONTACT_POINTS.start + 2, CONTACT_POINTS.stop, 3)
_ASSIST_PERIOD, _ASSIST_STANCE = AssistantGait.period, slice(AssistantGait.stance, AssistantGait.stance + 4)
JUMP_PHASES = ("none", "lower", "jump", "land", "settle")
_NONE, _LOWER, _JUMP, _LAND, _SETTLE = range(5)
_STAND = float(GAIT_NAMES.index("stand"))  # all legs in contact while lowering and settling


def touched_down(jcfg: JumpConfig, vz_prev: float, vz: float, wheel_z: np.ndarray, ground: float,
                 dt: float) -> bool:
    """Touch-down after a flight: the vertical velocity rose above free fall by jcfg.touchdown_dv
    within a tick (an impact), or a wheel is estimated on the ground the robot left."""
    return vz - (vz_prev - GRAVITY * dt) > jcfg.touchdown_dv or float(np.min(wheel_z)) < ground + 0.005


def jump_step(jcfg: JumpConfig, state: np.ndarray, request: tuple[float, float], est: EstimatedState,
              t: float, dt: float = 0.0125) -> np.ndarray:
    """The jump's phase machine (module docstring): the new state after a request (time, h_J) and
    the phases' durations; request time <= the newest handled means none."""
    new = state.copy()
    if request[0] > state[_J_SEEN] + 1e-9:
        new[_J_SEEN] = request[0]
        if state[_J_PHASE] == _NONE:  # _J_HCMD holds the driving height until the jump starts
            new[_J_PHASE], new[_J_T0], new[_J_H], new[_J_HCMD] = _LOWER, t, request[1], float(est.z)
    phase, elapsed = int(new[_J_PHASE]), t - new[_J_T0]
    if phase == _LOWER and elapsed >= jcfg.lower_height / jcfg.lower_rate:
        new[_J_PHASE], new[_J_T0], new[_J_YAW] = _JUMP, t, float(est.yaw)
        # h_J^cmd of Eq. 5.16: the apex h_J above the driving height (jump_planner.acceleration_target)
        new[_J_HCMD] = float(est.z) + acceleration_target(jcfg, new[_J_HCMD] + new[_J_H] - float(est.z))
    elif phase == _JUMP and elapsed >= jcfg.duration_s:
        new[_J_PHASE], new[_J_T0] = _LAND, t
    elif phase == _LAND and (elapsed >= jcfg.land_timeout_s or touched_down(
            jcfg, float(state[_J_VZ]), float(est.vz), est[:][_WHEEL_Z], float(state[_GROUND]), dt)):
        new[_J_PHASE], new[_J_T0] = _SETTLE, t
    elif phase == _SETTLE and elapsed >= jcfg.settle_s:
        new[_J_PHASE] = _NONE
    return new


def _lowering(jcfg: JumpConfig, state: np.ndarray, t: float) -> tuple[float, float]:
    """(height offset <= 0, its rate) of the jump's lowered pose in the lower and settle phases."""
    phase, elapsed = int(state[_J_PHASE]), t - state[_J_T0]
    if phase == _LOWER:
        depth = min(jcfg.lower_rate * elapsed, jcfg.lower_height)
        return -depth, -jcfg.lower_rate if depth < jcfg.lower_height else 0.0
    if phase == _SETTLE:
        depth = max(jcfg.lower_height - jcfg.lower_rate * elapsed, 0.0)
        return -depth, jcfg.lower_rate if depth > 0.0 else 0.0
    return 0.0, 0.0


def planner_tick(cfg: PlannerConfig, n: int, default_height: float, state: np.ndarray, command: np.ndarray,
                 estimate: np.ndarray, dt_tick: float, t: float,
                 assistant_gait: np.ndarray | None = None, jcfg: JumpConfig | None = None,
                 jump_request: np.ndarray | None = None) -> tuple[np.ndarray, BodyPlan]:
    """`planner_tick_packed` with the plan as a BodyPlan."""
    new, plan = planner_tick_packed(cfg, n, default_height, state, command, estimate, dt_tick, t, assistant_gait, jcfg,
                                    jump_request)
    return new, BodyPlan.unpack(plan, n)


def pack_planner_config(cfg: PlannerConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """planner_tick_packed's `packed`: the gait config, the gait table and the track config as kernel arrays."""
    return pack_gait_config(cfg), pack_gaits(), pack_track_config(cfg)


def planner_tick_packed(cfg: PlannerConfig, n: int, default_height: float, state: np.ndarray, command: np.ndarray,
                        estimate: np.ndarray, dt_tick: float, t: float,
                        assistant_gait: np.ndarray | None = None, jcfg: JumpConfig | None = None,
                        jump_request: np.ndarray | None = None,
                        packed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """One tick at time t: (new planner state, packed BodyPlan) from the previous state, the modified
    command (yaw frame) and the estimate. The first tick starts the track at the estimate.
    assistant_gait (5, optional): the driving assistant's period T and stance fractions (Eq. 5.39, 5.40),
    which replace the gait's own; the phase stays continuous (advance_gait changes its rate only).
    jcfg: the jump's config (JumpConfig() if None); jump_request (2, optional): (time, h_J) of the
    JumpTrigger's newest request, handled like a timeline `behavior: jump`.

    Non-finite command entries count as zero (the arbiter handles the fault); nothing non-finite
    is produced from finite state and estimate.
    packed: `pack_planner_config(cfg)` for the kernels (contact_planner.py, trajectory_planner.py), packed
    once by the LeafSystem; None packs them here.
    """
    gc, gaits, pk = pack_planner_config(cfg) if packed is None else packed
    c = ModifiedCommand(np.nan_to_num(command))
    est = EstimatedState(estimate)
    jcfg = JumpConfig() if jcfg is None else jcfg
    new = state.copy()
    if state[_STARTED] >= 0.5:
        request = (c.jump_time, c.jump_height) if int(round(c.behavior)) == 1 else (-1.0, 0.0)
        if (jump_request is not None and np.all(np.isfinite(jump_request))
                and jump_request[JumpRequest.time] > request[0]):
            request = (float(jump_request[JumpRequest.time]), float(jump_request[JumpRequest.height]))
        new = jump_step(jcfg, state, request, est, t, dt_tick)
    new[_J_VZ] = float(est.vz)
    j_phase = int(new[_J_PHASE])
    if j_phase == _NONE and state[_J_PHASE] == _SETTLE:  # back to driving-stepping: track at the estimate
        new[_TRACK], new[_HEADING] = np.array([est.x, est.y]), float(est.yaw) - c.yaw_off
    jumping = j_phase != _NONE
    if jumping:  # 5.1.2: only the driving velocity is kept
        c = ModifiedCommand(c[:].copy())
        c.v_step_x = c.v_step_y = c.a_step_x = c.a_step_y = c.v_yaw = c.a_yaw = 0.0
        c.gait = _STAND
    target = gait_target(gc, gaits, c.gait, c.gait_character)
    if (not jumping and assistant_gait is not None and np.all(np.isfinite(assistant_gait))
            and assistant_gait[_ASSIST_PERIOD] > 0.0):
        target[GaitTarget.period] = assistant_gait[_ASSIST_PERIOD]
        target[GaitTarget.stance:GaitTarget.stance + 4] = np.clip(assistant_gait[_ASSIST_STANCE], 0.0, 1.0)
    p_est, yaw_est = np.array([est.x, est.y]), float(est.yaw)
    if state[_STARTED] < 0.5:
        new[_STARTED], new[_TRACK], new[_HEADING] = 1.0, p_est, yaw_est - c.yaw_off
        new[_INTEGRAL], new[_GAIT] = 0.0, initial_gait_state(target)
        new[_GROUND] = float(np.mean(estimate[_WHEEL_Z]))
        new[_J_SEEN] = c.jump_time  # a request made before the start is not replayed
    else:
        new[_GAIT] = advance_gait(gc, state[_GAIT], target, dt_tick)
    heading = float(new[_HEADING])
    if j_phase in (_JUMP, _LAND):
        v_drive, a_drive = yaw_to_global(c.v_drive_x, c.v_drive_y, heading), yaw_to_global(c.a_drive_x, c.a_drive_y,
                                                                                            heading)
        if j_phase == _JUMP:
            plan = jump_plan(jcfg, n, estimate, t - new[_J_T0], float(new[_J_HCMD]), float(new[_J_YAW]), v_drive,
                             a_drive, t, dt_tick)
        else:
            plan = landing_plan(jcfg, n, estimate, t - new[_J_T0], float(new[_J_YAW]), v_drive, a_drive, t)
        new[_TRACK] = p_est  # the track follows the estimate through the flight (Eq. 5.20 plans from it)
        return new, plan.pack()
    low, low_rate = _lowering(jcfg, new, t)  # the jump's lowered default pose (5.1.2)
    return driving_plan(pk, gc, state, new, c[:], estimate, target, default_height, float(low), float(low_rate), n,
                        dt_tick, float(t), j_phase == _SETTLE, 1.0 if jumping else 0.0)


class TrajectoryContactPlanner(LeafSystem):
    """Thesis 5.1.2-5.1.3 (driving-stepping and driving-jumping) at the planner rate.

    Input ports:
      modified_command (ModifiedCommand layout, yaw frame; gait, gait_character and behaviour passed through)
      estimated_state (EstimatedState layout, model/estimated_state.py)
      assistant_gait (5, optional): gait period T then stance fraction per leg from the DrivingAssistant
        (Eq. 5.39, 5.40); unconnected, the gait table's (with the dynamic character).
      jump_request (2, optional): (time, h_J) of the JumpTrigger's newest request; unconnected, only
        the command's `behavior: jump` starts a jump.
    Output ports (state outputs, written by the periodic update; no direct feedthrough):
      body_plan (BodyPlan.size(N)): X_ref, S_ref, dt, x_cmd, the commands in G, contact and phase now,
        sub-phase durations, behaviour and the plan's time (model/plan_ports.py).
      contact_schedule (8): s_phi per leg then the sub-phase (-1 for legs that never swing), the
        estimator's input (Eq. 4.8/4.9).
    State (Context only): the planner state (planner_tick), the published body_plan and contact_schedule.
    planner_tick runs its gait and X_ref arithmetic as kernels (contact_planner.py, trajectory_planner.py).
    """

    def __init__(self, cfg: PlannerConfig, horizon_steps: int, default_height: float, rate_hz: float,
                 offset_s: float = 0.0, jump: JumpConfig | None = None):
        super().__init__()
        self._cfg, self._n, self._h, self._dt = cfg, int(horizon_steps), float(default_height), 1.0 / rate_hz
        self._jump = JumpConfig() if jump is None else jump
        self._packed = pack_planner_config(cfg)  # the kernels' arguments, packed once
        warm_up_gait(*self._packed[:2], self._n)
        warm_up_planner(*self._packed, self._n)
        self._cmd = self.DeclareVectorInputPort("modified_command", MODIFIED_COMMAND_SIZE)
        self._est = self.DeclareVectorInputPort("estimated_state", ESTIMATE_SIZE)
        self._assist = self.DeclareVectorInputPort("assistant_gait", ASSISTANT_GAIT_SIZE)
        self._request = self.DeclareVectorInputPort("jump_request", JUMP_REQUEST_SIZE)
        self._state = self.DeclareDiscreteState(PLANNER_STATE_SIZE)
        # Until the first tick: a stand plan at the origin (finite, dt > 0), so readers need no special case.
        _, plan = planner_tick_packed(cfg, self._n, self._h, np.zeros(PLANNER_STATE_SIZE),
                                      np.zeros(MODIFIED_COMMAND_SIZE), initial_estimate(), self._dt, 0.0,
                                      packed=self._packed)
        self._plan = self.DeclareDiscreteState(plan)
        self._schedule = self.DeclareDiscreteState(np.concatenate([np.ones(4), -np.ones(4)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, offset_s, self._update)
        self.DeclareStateOutputPort("body_plan", self._plan)
        self.DeclareStateOutputPort("contact_schedule", self._schedule)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        prev = context.get_discrete_state(self._state).get_value()
        assist = self._assist.Eval(context) if self._assist.HasValue(context) else None
        request = self._request.Eval(context) if self._request.HasValue(context) else None
        new, plan = planner_tick_packed(self._cfg, self._n, self._h, prev, self._cmd.Eval(context),
                                        self._est.Eval(context), self._dt, context.get_time(), assist, self._jump,
                                        request, self._packed)
        discrete_state.set_value(self._state, new)
        discrete_state.set_value(self._plan, plan)
        discrete_state.set_value(self._schedule, contact_schedule(plan, self._n))
