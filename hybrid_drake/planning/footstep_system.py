"""The footstep planner (thesis 5.2) as the LeafSystem `FootstepPlanner`; its math is the kernel
`footstep_kernels.footstep_update`.

Rate: the whole block runs at the WBIC rate (500 Hz), because the swing feet's command moves
within a planner tick (a 0.2 s swing is 2.5 planner ticks). P_ref, for the MPC at the planner
rate, is recomputed only when a new body_plan arrives (its t_plan changes) and held in the
Context in between; the feet command is evaluated every tick at the time since the plan.
One block instead of two keeps the lift-off/touch-down bookkeeping in one place.

Measured feet: with `leg_joint_position` connected, the wheels' touch-down points are the
wheel-aware kinematics of Eq. 4.4 on the encoders, placed in G by the estimated body pose
(`footstep_kernels.touchdown_points`); unconnected, the estimate's contact points. The kinematic
form is exact at touch-down, where the estimator's contact states still carry their large
swing-phase variance, and it is what the stance anchors (the MPC's moment arms) follow every tick.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.locomotion_config import FootstepConfig
from hybrid_drake.model.estimated_state import ESTIMATE_SIZE
from hybrid_drake.model.kinematics import LegGeometry
from hybrid_drake.model.plan_ports import (
    A_Z_APEX,
    ASSISTANT_SIZE,
    BodyPlan,
    FeetPlan,
)
from hybrid_drake.planning.footstep_kernels import (
    footstep_state_size,
    footstep_update,
    pack_leg_geometry,
    shoulders,
    warm_up_footstep,
)
from hybrid_drake.planning.swing_kernels import (
    pack_footstep_config,
)

__all__ = ["ASSISTANT_SIZE", "FootstepPlanner"]


class FootstepPlanner(LeafSystem):
    """Thesis 5.2 (driving-stepping; the jump's flight of 5.2.3 towards jump_target) at the WBIC rate.

    Input ports:
      body_plan (BodyPlan.size(N)), from TrajectoryContactPlanner
      estimated_state (EstimatedState layout)
      leg_joint_position (12, optional): the encoders, for the measured feet (module docstring).
      assistant_command (ASSISTANT_SIZE, optional): z_apex per leg, then the corrective foot velocity
        p_dot_assistant (4, 3) in G of Eq. 5.37. Unconnected: swing_height from the config and zero correction.
    Output ports (state output, written by the periodic update):
      feet_plan (FeetPlan.size(N)): P_ref (R frame), the feet command p, p_dot, p_ddot in G, z_apex.
    State (Context only, footstep_kernels.S_*): stance anchors, lift-off points, landing targets, ground
    heights, last contact, the cached P_ref; and the published feet_plan.
    """

    def __init__(self, cfg: FootstepConfig, geom: LegGeometry, horizon_steps: int, rate_hz: float,
                 offset_s: float = 0.0, jump_target: list[float] | None = None):
        super().__init__()
        self._cfg, self._n, self._dt = cfg, int(horizon_steps), 1.0 / rate_hz
        self._jump_target = np.zeros(3) if jump_target is None else np.array(jump_target, dtype=float)
        self._p_sh, self._geom = np.ascontiguousarray(shoulders(geom), dtype=float), geom
        # The kernel's arguments, packed once (issue 10): config, leg geometry, encoders when unconnected.
        self._fc, self._legs = pack_footstep_config(cfg), pack_leg_geometry(geom)
        self._r, self._b_end, self._no_q = float(geom.r), float(geom.b_end), np.zeros(12)
        warm_up_footstep(self._fc, self._p_sh, self._n, self._legs, self._r, self._b_end)
        self._default_assist = np.zeros(ASSISTANT_SIZE)
        self._default_assist[A_Z_APEX:A_Z_APEX + 4] = cfg.swing_height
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
        new, out = footstep_update(self._fc, self._p_sh, self._legs, self._r, self._b_end,
                                   context.get_discrete_state(self._state).get_value(), self._plan.Eval(context), est,
                                   assist, q, has_q, self._n, context.get_time(), self._dt, self._jump_target)
        discrete_state.set_value(self._state, new)
        discrete_state.set_value(self._out, out)
