"""The simulated terrain sensor (issue #12): the ground height along the robot's heading ahead of
it, from the scene's geometry in Drake's SceneGraph, as a depth camera on the robot would give it.

The profile layout (JumpConfig.profile_*): heights in G at distances profile_start + k
profile_resolution ahead of the body origin along its heading (k = 0..profile_samples - 1).

Each sample is a vertical ray cast down from high above it against every box of the scene that
is not part of the robot (the ground box and the obstacles, found through the SceneGraph's
inspector, posed by the QueryObject): the highest hit is the height there (0 where nothing is hit).
The ray-box intersection is the slab method on the box's own axes, so rotated boxes work too.
Signed-distance probes (QueryObject.ComputeSignedDistanceToPoint) gave the same profile but cost
30 ms per 100-sample profile (0.6 s of CPU per simulated second at 20 Hz); the ray casts ~0.1 ms.
Shapes other than boxes are not seen (the scenarios' terrain is boxes only, sim/plant.py).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Box, QueryObject, Role
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.config.sensors_config import TerrainNoise

PROBE_HEIGHT = 2.0  # m above the body: rays start above any obstacle a jump is tried over


def profile_distances(cfg: JumpConfig) -> np.ndarray:
    """Distances ahead of the body (m) of the profile's samples."""
    return cfg.profile_start + cfg.profile_resolution * np.arange(cfg.profile_samples)


def ray_box_heights(origins: np.ndarray, R_WB: np.ndarray, p_WB: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Height (K,) where vertical rays cast down from origins (K, 3) first hit a box (pose R_WB,
    p_WB, half extents `half`), -inf where they miss it (slab method in the box frame)."""
    o = (origins - p_WB) @ R_WB  # rows: R_WB^T (o - p)
    d = -R_WB[2, :]  # the direction (0, 0, -1) in the box frame
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    parallel = np.abs(d) < 1e-12
    inside = np.abs(o) <= half
    lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    t_near, t_far = lo.max(axis=1), hi.min(axis=1)
    hit = (t_near <= t_far) & (t_far >= 0.0)
    return np.where(hit, origins[:, 2] - np.maximum(t_near, 0.0), -np.inf)


class TerrainSensor(LeafSystem):
    """Height profile ahead of the robot (module docstring).

    Input ports:
      geometry_query (abstract QueryObject, from the SceneGraph)
      robot_state (plant state of the robot instance: quaternion w x y z, xyz, ... first)
    Output ports (from discrete state, updated at noise.rate_hz):
      terrain_profile (JumpConfig.profile_samples): heights in G, m, with white noise.
    State: the published profile. Noise: a generator seeded by (seed, tick), so runs repeat.
    """

    def __init__(self, cfg: JumpConfig, noise: TerrainNoise, scene_graph, plant, robot_instance, seed: int):
        super().__init__()
        self._cfg, self._noise, self._seed = cfg, noise, int(seed)
        self._dist = profile_distances(cfg)
        inspector = scene_graph.model_inspector()
        robot = {plant.GetBodyFrameIdOrThrow(b) for b in plant.GetBodyIndices(robot_instance)}
        # The scene's boxes (constant: ids and sizes), posed from the QueryObject each update.
        self._boxes = []
        for g in inspector.GetAllGeometryIds(Role.kProximity):
            shape = inspector.GetShape(g)
            if inspector.GetFrameId(g) not in robot and isinstance(shape, Box):
                self._boxes.append((g, 0.5 * np.array([shape.width(), shape.depth(), shape.height()])))
        self._query = self.DeclareAbstractInputPort("geometry_query", scene_graph.get_query_output_port().Allocate())
        self._state_in = self.DeclareVectorInputPort("robot_state", plant.num_multibody_states(robot_instance))
        self._period = 1.0 / noise.rate_hz
        out = self.DeclareDiscreteState(cfg.profile_samples)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareStateOutputPort("terrain_profile", out)

    def heights(self, query: QueryObject, origins: np.ndarray) -> np.ndarray:
        """Highest box surface under each of origins (K, 3); 0 where there is none."""
        best = np.full(len(origins), -np.inf)
        for g, half in self._boxes:
            X = query.GetPoseInWorld(g)
            best = np.maximum(best, ray_box_heights(origins, X.rotation().matrix(), X.translation(), half))
        return np.where(np.isfinite(best), best, 0.0)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        x = self._state_in.Eval(context)
        qw, qx, qy, qz = x[0:4]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        base = x[4:7]
        pts = np.empty((len(self._dist), 3))
        pts[:, 0] = base[0] + math.cos(yaw) * self._dist
        pts[:, 1] = base[1] + math.sin(yaw) * self._dist
        pts[:, 2] = base[2] + PROBE_HEIGHT
        heights = self.heights(self._query.Eval(context), pts)
        tick = int(round(context.get_time() / self._period))
        rng = np.random.default_rng((self._seed, tick))
        state.set_value(0, heights + rng.normal(0.0, self._noise.height_noise, len(heights)))
