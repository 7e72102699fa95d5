"""The footstep planner (thesis 5.2) as one tick (`footstep_tick`, numpy in / numpy out) and its
LeafSystem `FootstepPlanner`.

Rate: the whole block runs at the WBIC rate (500 Hz), because the swing feet's command moves
within a planner tick (a 0.2 s swing is 2.5 planner ticks). P_ref, for the MPC at the planner
rate, is recomputed only when a new body_plan arrives (its t_plan changes) and held in the
Context in between; the feet command is evaluated every tick at the time since the plan.
One block instead of two keeps the lift-off/touch-down bookkeeping in one place.

Measured feet: with `leg_joint_position` connected, the wheels' touch-down points are the
wheel-aware kinematics of Eq. 4.4 on the encoders, placed in G by the estimated body pose
(`measured_feet`); unconnected, the estimate's contact points. The kinematic form is exact at
touch-down, where the estimator's contact states still carry their large swing-phase variance,
and it is what the stance anchors (the MPC's moment arms) follow every tick.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.locomotion_config import FootstepConfig
from hybrid_drake.model.estimated_state import (
    ANGULAR_VELOCITY_G,
    CONTACT_POINTS,
    ESTIMATE_SIZE,
    POSITION,
    RPY,
    VELOCITY,
)
from hybrid_drake.model.kinematics import LegGeometry, touchdown_point
from hybrid_drake.model.plan_ports import BodyPlan, FeetPlan
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.footstep_kernels import (
    footstep_update_k,
    pack_footstep_config,
    pack_leg_geometry,
    warm_up_footstep,
)
from hybrid_drake.planning.footstep_planner import (
    feet_command_at,
    feet_trajectory,
    landing_offsets,
    phase_at,
    plan_origin,
    shoulders,
)

# Footstep state: anchor (4, 3) G, lift_off (4, 3) R, landing (4, 3) R, ground (4), contact (4),
# started, t_plan of the cached P_ref, then P_ref (N, 4, 3).
_ANCHOR, _LIFT, _LAND, _GROUND, _CONTACT = slice(0, 12), slice(12, 24), slice(24, 36), slice(36, 40), slice(40, 44)
_STARTED, _T_PLAN, _P_REF = 44, 45, 46
ASSISTANT_SIZE = 16  # z_apex per leg (4), then p_dot_assistant (4, 3) in G (Eq. 5.37)


def footstep_state_size(n: int) -> int:
    return _P_REF + 12 * n


def measured_feet(geom: LegGeometry, estimate: np.ndarray, q_legs: np.ndarray) -> np.ndarray:
    """Touch-down points (4, 3) in G: Eq. 4.4 on the measured joint angles, hip offsets, rotated and
    moved by the estimated body pose (Eq. 4.1)."""
    p_b = touchdown_point(geom, np.asarray(q_legs, dtype=float).reshape(4, 3)) + geom.hip_offsets
    return estimate[POSITION] + p_b @ rotation_rpy(estimate[RPY]).T


def footstep_tick(cfg: FootstepConfig, p_sh: np.ndarray, state: np.ndarray, plan_vec: np.ndarray,
                  estimate: np.ndarray, assistant: np.ndarray, n: int, t: float,
                  dt_tick: float, feet: np.ndarray | None = None,
                  jump_target: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One tick at time t: (new footstep state, FeetPlan vector). feet (4, 3): measured touch-down
    points in G (`measured_feet`); None uses the estimate's contact points. jump_target (3): p_planner
    of Eq. 5.34 for a jump's flight (5.2.3), zero if None."""
    plan = BodyPlan.unpack(plan_vec, n)
    z_apex, v_assist = assistant[:4], assistant[4:].reshape(4, 3)
    tau = max(0.0, t - plan.t_plan)
    contact, phase = phase_at(plan, tau)
    s = state.copy()
    anchor, lift_off = s[_ANCHOR].reshape(4, 3), s[_LIFT].reshape(4, 3)
    landing, ground = s[_LAND].reshape(4, 3), s[_GROUND]
    cp = estimate[CONTACT_POINTS].reshape(4, 3) if feet is None else feet
    p_est, rpy_est = estimate[POSITION], estimate[RPY]
    rsh_est = p_sh @ rotation_rpy(rpy_est).T  # the shoulders now, R frame (also Eq. 5.27's lever arms)
    measured_rel = cp - p_est - rsh_est  # p_hat of the wheels now (R, from the shoulder)
    theta0, p0, theta_dot, p_dot = plan_origin(plan)
    now_c = contact > 0.5
    if s[_STARTED] < 0.5:
        s[_STARTED] = 1.0
        anchor, lift_off, ground = cp.copy(), measured_rel.copy(), cp[:, 2].copy()
        prev_c = now_c
    else:
        prev_c = s[_CONTACT] > 0.5
    lift = prev_c & ~now_c
    touch = ~prev_c & now_c
    ground = np.where(lift | touch, cp[:, 2], ground)
    lift_off = np.where(lift[:, None], measured_rel, lift_off)
    # Stance: moves with v_d in G (Eq. 5.30 read in G); re-anchored on touch-down or a large slip,
    # and held on the measured wheel every tick when the kinematics are available.
    anchor = anchor + np.where(prev_c[:, None] & now_c[:, None], plan.v_drive * dt_tick, 0.0)
    slip = np.linalg.norm(anchor[:, :2] - cp[:, :2], axis=1) > cfg.reanchor_distance
    follow = now_c if feet is not None else np.zeros(4, dtype=bool)
    anchor = np.where((touch | slip | follow)[:, None], cp, anchor)
    anchor[:, 2] = np.where(now_c, ground, anchor[:, 2])

    # Landing target of the swinging legs (Eq. 5.23 from the estimate), frozen once xy has arrived.
    p_body = p0 + p_dot * tau
    rsh = p_sh @ rotation_rpy(theta0 + theta_dot * tau).T
    height = float(p_body[2] - ground.mean())
    off = landing_offsets(cfg, plan.stance_s, estimate[VELOCITY], estimate[ANGULAR_VELOCITY_G], rsh_est,
                          plan.v_step, plan.v_drive, height)
    off[:, 2] = ground - p_body[2] - rsh[:, 2]
    if plan.behavior > 0.5:  # a jump lands at the leg's height below the shoulder at lift-off (5.2.3)
        off[:, 2] = np.where(lift, measured_rel[:, 2], lift_off[:, 2])
    if cfg.landing_from_estimate:  # from the shoulder where the body is, not where the plan has it
        off[:, :2] += (p_est + rsh_est - p_body - rsh)[:, :2]
    moving = ~now_c & (phase < cfg.xy_finish)
    landing = np.where((moving | lift)[:, None], off, landing)

    if state[_STARTED] < 0.5 or state[_T_PLAN] != plan.t_plan:
        c_plan, ph_plan = plan.contact, plan.phase
        p_ref = feet_trajectory(cfg, plan, p_sh, anchor, lift_off, landing, ground, z_apex, c_plan, ph_plan,
                                jump_target)
        s[_P_REF:] = p_ref.ravel()
        s[_T_PLAN] = plan.t_plan
    p_ref = s[_P_REF:].reshape(n, 4, 3)
    pos, vel, acc = feet_command_at(cfg, plan, p_body, p_dot, rsh, contact, phase, anchor, lift_off, landing, z_apex,
                                    v_assist, jump_target)
    s[_ANCHOR], s[_LIFT], s[_LAND] = anchor.ravel(), lift_off.ravel(), landing.ravel()
    s[_GROUND], s[_CONTACT] = ground, contact
    return s, FeetPlan(p_ref, pos, vel, acc, z_apex.copy()).pack()


class FootstepPlanner(LeafSystem):
    """Thesis 5.2 (driving-stepping; the jump's flight of 5.2.3 towards jump_target) at the WBIC rate.

    Input ports:
      body_plan (BodyPlan.size(N)), from TrajectoryContactPlanner
      estimated_state (EstimatedState layout)
      leg_joint_position (12, optional): the encoders, for the measured feet (module docstring).
      assistant_command (16, optional): z_apex per leg, then the corrective foot velocity p_dot_assistant
        (4, 3) in G of Eq. 5.37. Unconnected: swing_height from the config and zero correction.
    Output ports (state output, written by the periodic update):
      feet_plan (FeetPlan.size(N)): P_ref (R frame), the feet command p, p_dot, p_ddot in G, z_apex.
    State (Context only): stance anchors, lift-off points, landing targets, ground heights, last
    contact, the cached P_ref and the published feet_plan.
    The update runs as the kernel footstep_kernels.footstep_update_k: `measured_feet` and `footstep_tick`.
    """

    def __init__(self, cfg: FootstepConfig, geom: LegGeometry, horizon_steps: int, rate_hz: float,
                 offset_s: float = 0.0, jump_target: list[float] | None = None):
        super().__init__()
        self._cfg, self._n, self._dt = cfg, int(horizon_steps), 1.0 / rate_hz
        self._jump_target = np.zeros(3) if jump_target is None else np.array(jump_target, dtype=float)
        self._p_sh, self._geom = np.ascontiguousarray(shoulders(geom), dtype=float), geom
        # The kernels' arguments, packed once (issue 10): config, leg geometry, encoders when unconnected.
        self._fc, self._legs = pack_footstep_config(cfg), pack_leg_geometry(geom)
        self._r, self._b_end, self._no_q = float(geom.r), float(geom.b_end), np.zeros(12)
        warm_up_footstep(self._fc, self._p_sh, self._n, self._legs, self._r, self._b_end)
        self._default_assist = np.concatenate([np.full(4, cfg.swing_height), np.zeros(12)])
        self._plan = self.DeclareVectorInputPort("body_plan", BodyPlan.size(self._n))
        self._est = self.DeclareVectorInputPort("estimated_state", ESTIMATE_SIZE)
        self._assist = self.DeclareVectorInputPort("assistant_command", ASSISTANT_SIZE)
        self._q_legs = self.DeclareVectorInputPort("leg_joint_position", 12)
        self._state = self.DeclareDiscreteState(footstep_state_size(self._n))
        self._out = self.DeclareDiscreteState(FeetPlan.size(self._n))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, offset_s, self._update)
        self.DeclareStateOutputPort("feet_plan", self._out)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        assist = self._assist.Eval(context) if self._assist.HasValue(context) else self._default_assist
        est = self._est.Eval(context)
        has_q = self._q_legs.HasValue(context)
        q = self._q_legs.Eval(context) if has_q else self._no_q
        new, out = footstep_update_k(self._fc, self._p_sh, self._legs, self._r, self._b_end,
                                     context.get_discrete_state(self._state).get_value(), self._plan.Eval(context), est,
                                     assist, q, has_q, self._n, context.get_time(), self._dt, self._jump_target)
        discrete_state.set_value(self._state, new)
        discrete_state.set_value(self._out, out)
