"""The simulated terrain sensor (issue #12): the ground height along the robot's heading ahead of
it, by Drake geometry queries against the scene, as a depth camera on the robot would give it.

The profile layout (JumpConfig.profile_*): heights in G at distances profile_start + k
profile_resolution ahead of the body origin along its heading (k = 0..profile_samples - 1).

Each sample is a vertical probe: the signed distance from a point high above the sample to every
world-fixed geometry (the ground and the scenario's obstacles; the robot's own geometry is left
out); a geometry whose nearest point lies straight below the probe is a surface under it, and
the highest such surface is the height there. Exact for the ground half-space and for boxes
(convex shapes seen from above).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import QueryObject
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.config.sensors_config import TerrainNoise

PROBE_HEIGHT = 2.0  # m above the body: above any obstacle a jump is tried over


def profile_distances(cfg: JumpConfig) -> np.ndarray:
    """Distances ahead of the body (m) of the profile's samples."""
    return cfg.profile_start + cfg.profile_resolution * np.arange(cfg.profile_samples)


def probe_heights(query: QueryObject, points: np.ndarray, world_geometries: set) -> np.ndarray:
    """Height of the highest world geometry straight below each of points (K, 3); 0 if none."""
    out = np.zeros(len(points))
    for k, p in enumerate(points):
        best = -np.inf
        for d in query.ComputeSignedDistanceToPoint(p, 10.0):
            if d.id_G not in world_geometries:
                continue
            # The nearest point in G: p minus the distance along the gradient.
            below = p - d.distance * np.asarray(d.grad_W)
            if abs(below[0] - p[0]) < 1e-6 and abs(below[1] - p[1]) < 1e-6:
                best = max(best, float(below[2]))
        out[k] = best if np.isfinite(best) else 0.0
    return out


class TerrainSensor(LeafSystem):
    """Height profile ahead of the robot (module docstring).

    Input ports:
      geometry_query (abstract QueryObject, from the SceneGraph)
      robot_state (plant state of the robot instance: quaternion w x y z, xyz, ... first)
    Output ports (from discrete state, updated at noise.rate_hz):
      terrain_profile (JumpConfig.profile_samples): heights in G, m, with white noise.
    State: the published profile. Noise: a generator seeded by (seed, tick), so runs repeat.
    """

    def __init__(self, cfg: JumpConfig, noise: TerrainNoise, scene_graph, plant, seed: int):
        super().__init__()
        self._cfg, self._noise, self._seed = cfg, noise, int(seed)
        self._dist = profile_distances(cfg)
        inspector = scene_graph.model_inspector()
        world = plant.GetBodyFrameIdOrThrow(plant.world_body().index())
        self._world = {g for g in inspector.GetGeometries(world)}
        self._query = self.DeclareAbstractInputPort("geometry_query", scene_graph.get_query_output_port().Allocate())
        self._state_in = self.DeclareVectorInputPort("robot_state", plant.num_multibody_states())
        self._period = 1.0 / noise.rate_hz
        out = self.DeclareDiscreteState(cfg.profile_samples)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareStateOutputPort("terrain_profile", out)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        x = self._state_in.Eval(context)
        qw, qx, qy, qz = x[0:4]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        base = x[4:7]
        pts = np.empty((len(self._dist), 3))
        pts[:, 0] = base[0] + math.cos(yaw) * self._dist
        pts[:, 1] = base[1] + math.sin(yaw) * self._dist
        pts[:, 2] = base[2] + PROBE_HEIGHT
        heights = probe_heights(self._query.Eval(context), pts, self._world)
        tick = int(round(context.get_time() / self._period))
        rng = np.random.default_rng((self._seed, tick))
        state.set_value(0, heights + rng.normal(0.0, self._noise.height_noise, len(heights)))
