"""JumpTrigger (issue #12; the thesis's future work, 7): decides from the terrain profile ahead and
the estimated state alone whether to jump, how high, and when. It never reads the scenario.

Decision (`decide`): the ground is the profile's first samples (under the front wheels); the
obstacle is the first run of samples higher than trigger_min_height above it, its height H the
highest of them, its depth where the profile comes back down (no end in range: a step, landed
on step_landing_depth past its edge). Lower than trigger_min_height the wheels take it (driving
assistant), higher than trigger_max_height no jump is tried. h_J = clip(gain H + margin, h_min,
h_max). Timing (thesis 5.1.2: the jump starts at a distance given by its duration and the speed):
the body should be over the obstacle's middle at the flight's apex, t_apex after the request
(lowering, t_acc, then v0 / g, v0 the take-off speed of jump_planner.acceleration_target), so the
request goes out once that middle is no farther ahead than v t_apex + trigger_lead.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.model.estimated_state import ESTIMATE_SIZE, EstimatedState
from hybrid_drake.planning.jump_planner import GRAVITY, JUMP_REQUEST_SIZE, JumpRequest, acceleration_target

GROUND_SAMPLES = 3  # profile samples that give the ground height under the front wheels


def apex_time(cfg: JumpConfig, h_j: float) -> float:
    """Time from a request to the flight's apex (module docstring)."""
    d = acceleration_target(cfg, h_j + cfg.lower_height)
    return cfg.lower_height / cfg.lower_rate + cfg.t_acc + (2.0 * d / cfg.t_acc) / GRAVITY


def find_obstacle(cfg: JumpConfig, profile: np.ndarray, distances: np.ndarray) -> tuple[float, float, float] | None:
    """(height above the ground, start, end) of the first obstacle in the profile, m; end = inf for
    a step that does not come back down within range; None if nothing stands out."""
    ground = float(np.median(profile[:GROUND_SAMPLES]))
    high = profile - ground > cfg.trigger_min_height
    if not high.any():
        return None
    i0 = int(np.argmax(high))
    rest = ~high[i0:]
    i1 = i0 + int(np.argmax(rest)) if rest.any() else None
    height = float(np.max(profile[i0:i1] if i1 is not None else profile[i0:]) - ground)
    return height, float(distances[i0]), float(distances[i1]) if i1 is not None else float("inf")


def decide(cfg: JumpConfig, profile: np.ndarray, distances: np.ndarray, speed: float) -> float | None:
    """h_J if a jump should start now, else None (module docstring)."""
    if not np.all(np.isfinite(profile)) or speed <= 0.1:
        return None
    found = find_obstacle(cfg, profile, distances)
    if found is None:
        return None
    height, start, end = found
    if not cfg.trigger_min_height < height <= cfg.trigger_max_height:
        return None
    h_j = float(np.clip(cfg.trigger_height_gain * height + cfg.trigger_height_margin, cfg.h_min, cfg.h_max))
    middle = 0.5 * (start + end) if np.isfinite(end) else start + cfg.step_landing_depth
    return h_j if middle <= speed * apex_time(cfg, h_j) + cfg.trigger_lead else None


class JumpTrigger(LeafSystem):
    """Terrain-triggered jump requests at the planner rate.

    Input ports:
      terrain_profile (JumpConfig.profile_samples): ground heights ahead along the heading, m (G).
      estimated_state (EstimatedState layout).
    Output ports (from discrete state):
      jump_request (2, jump_planner.JumpRequest): (time, h_J) of the newest request; time -1 before any.
    State: the published request.
    """

    def __init__(self, cfg: JumpConfig, rate_hz: float, offset_s: float = 0.0):
        super().__init__()
        self._cfg = cfg
        self._dist = cfg.profile_start + cfg.profile_resolution * np.arange(cfg.profile_samples)
        self._profile = self.DeclareVectorInputPort("terrain_profile", cfg.profile_samples)
        self._est = self.DeclareVectorInputPort("estimated_state", ESTIMATE_SIZE)
        none = np.zeros(JUMP_REQUEST_SIZE)
        none[JumpRequest.time] = -1.0
        out = self.DeclareDiscreteState(none)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, offset_s, self._update)
        self.DeclareStateOutputPort("jump_request", out)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        if not self._cfg.trigger or not self._profile.HasValue(context):
            return
        last = context.get_discrete_state(0).get_value()
        t = context.get_time()
        if last[JumpRequest.time] >= 0.0 and t - last[JumpRequest.time] < self._cfg.trigger_cooldown_s:
            return
        est = EstimatedState(self._est.Eval(context))
        yaw = float(est.yaw)
        speed = float(np.cos(yaw) * est.vx + np.sin(yaw) * est.vy)
        h_j = decide(self._cfg, self._profile.Eval(context), self._dist, speed)
        if h_j is not None:
            request = np.empty(JUMP_REQUEST_SIZE)
            request[JumpRequest.time], request[JumpRequest.height] = t, h_j
            state.set_value(0, request)
