"""metrics.json `jump` (issue #12) and the plot of Figure 6.4, from a run's logs.

A jump is counted where the planned behaviour (body_plan's behaviour) leaves driving-stepping (0).
Its window runs from there to the return to 0. Clearance (`geometry_clearance`): the smallest
signed distance between any robot geometry (wheels, legs, body) and any obstacle over the logged
states, by SceneGraph's signed-distance queries (negative: penetration, i.e. a touch). Without a
context, `min_clearance` bounds it from below with the wheels as spheres of the tire radius.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hybrid_drake.app.metrics import quat_to_rpy


def jump_windows(t: np.ndarray, behavior: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) sample indices of each jump: behaviour > 0.5 from start until end (exclusive)."""
    on = behavior > 0.5
    edges = np.flatnonzero(np.diff(on.astype(int)))
    starts = [i + 1 for i in edges if not on[i]]
    ends = [i + 1 for i in edges if on[i]]
    out = []
    for s in starts:
        e = next((x for x in ends if x > s), len(t))
        out.append((s, e))
    return out


def box_distance(points: np.ndarray, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Distance (K,) from points (K, 3) to an axis-aligned box (0 inside)."""
    d = np.abs(points - center) - 0.5 * size
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1)


def min_clearance(wheel_centres: np.ndarray, radius: float, boxes: list[tuple[np.ndarray, np.ndarray]]) -> float | None:
    """Smallest wheel-obstacle distance over the run (negative: penetration); None without obstacles.
    wheel_centres (T, 4, 3) in G; boxes [(center, size)]."""
    if not boxes:
        return None
    pts = wheel_centres.reshape(-1, 3)
    return float(min(np.min(box_distance(pts, c, s)) for c, s in boxes) - radius)


def jump_metrics(t: np.ndarray, q: np.ndarray, v: np.ndarray, behavior: np.ndarray, jump_height: np.ndarray,
                 drive_cmd: np.ndarray, clearance: float | None) -> dict[str, Any] | None:
    """metrics.json `jump`, or None if no jump ran. q, v: the plant's base states (quaternion, xyz |
    omega, v); jump_height: the user's h_J over time; drive_cmd: the commanded forward speed."""
    windows = jump_windows(t, behavior)
    if not windows:
        return None
    heights, rises, ratios, tilts, speeds = [], [], [], [], []
    rpy = quat_to_rpy(q[:, 0:4])
    for s, e in windows:
        z_before = float(q[max(s - 1, 0), 6])
        z_max = float(np.max(q[s:e, 6]))
        heights.append(z_max)
        rises.append(z_max - z_before)
        h_cmd = float(jump_height[s])
        ratios.append((z_max - z_before) / h_cmd if h_cmd > 0 else None)
        land = (t >= t[min(e, len(t) - 1)] - 0.6) & (t <= t[min(e, len(t) - 1)] + 0.5)
        tilts.append(float(np.degrees(np.max(np.hypot(rpy[land, 0], rpy[land, 1])))) if land.any() else None)
        mid = t[s] + 0.5 * (t[min(e, len(t) - 1)] - t[s])
        around = (t >= mid - 1.0) & (t <= mid + 1.0)
        cmd = float(np.mean(drive_cmd[around]))
        speeds.append(float(np.mean(v[around, 3]) / cmd) if cmd > 1e-3 else None)
    return {"count": len(windows), "max_base_height_m": max(heights), "rise_m": rises,
            "rise_ratio": ratios, "landing_tilt_deg": tilts, "min_clearance_m": clearance,
            "speed_retained": min((x for x in speeds if x is not None), default=None),
            "start_s": [float(t[s]) for s, _ in windows]}


def wheel_centres(plant, q: np.ndarray, legs: list[str]) -> np.ndarray:
    """(T, 4, 3) wheel centres in G for the logged plant positions q (T, nq), by the plant's kinematics."""
    ctx = plant.CreateDefaultContext()
    bodies = [plant.GetBodyByName(f"{leg}_wheel_link") for leg in legs]
    out = np.empty((len(q), len(bodies), 3))
    for k, qk in enumerate(q):
        plant.SetPositions(ctx, qk)
        for i, b in enumerate(bodies):
            out[k, i] = plant.EvalBodyPoseInWorld(ctx, b).translation()
    return out


def obstacle_boxes(obstacles) -> list[tuple[np.ndarray, np.ndarray]]:
    """(center, size) of the scenario's boxes; a rotated box by its bounding box (a larger box:
    the clearance is then a lower bound)."""
    from hybrid_drake.model.rotations import rotation_rpy

    out = []
    for o in obstacles:
        R = np.abs(rotation_rpy(np.array(o.rpy, dtype=float)))
        out.append((np.array(o.center, dtype=float), R @ np.array(o.size, dtype=float)))
    return out


def save_jump_plot(path, t: np.ndarray, q: np.ndarray, wheels: np.ndarray, radius: float,
                   boxes: list[tuple[np.ndarray, np.ndarray]], window: tuple[int, int]) -> None:
    """Figure 6.4: FR and HR wheel heights (lowest point of the tire) and the base height over the
    first jump, against the distance driven, the obstacles drawn as their side view."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    s, e = window
    t_lo, t_hi = t[s] - 0.3, t[min(e, len(t) - 1)] + 0.3
    sel = (t >= t_lo) & (t <= t_hi)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(q[sel, 4], q[sel, 6], color="tab:green", label="base height")
    ax.plot(wheels[sel, 0, 0], wheels[sel, 0, 2] - radius, color="red", label="FR wheel (lowest point)")
    ax.plot(wheels[sel, 2, 0], wheels[sel, 2, 2] - radius, color="magenta", label="HR wheel (lowest point)")
    for c, size in boxes:
        ax.add_patch(Rectangle((c[0] - size[0] / 2, c[2] - size[2] / 2), size[0], size[2], color="0.6",
                               label="obstacle"))
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("height (m)")
    ax.set_title(f"Jump at t = {t[s]:.2f} s (Figure 6.4)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def geometry_clearance(sim, root_context, q: np.ndarray, stride: int = 1) -> float | None:
    """Smallest signed distance between a robot geometry (wheels, legs, body) and a geometry that
    is not the robot's (the ground is left out: the ground box's top is at z = 0 and sits below
    every obstacle) over the logged plant positions q (T, nq), by SceneGraph's
    ComputeSignedDistancePairwiseClosestPoints; None without obstacles. Uses a copy of the context."""
    from pydrake.geometry import Role

    plant = sim.plant
    ctx = root_context.Clone()
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    sg = next(s for s in (sim.diagram.GetSystems()) if s.get_name() == "scene_graph")
    sg_ctx = sg.GetMyContextFromRoot(ctx)
    inspector = sg.model_inspector()
    robot = {plant.GetBodyFrameIdOrThrow(b) for b in plant.GetBodyIndices(sim.robot_instance)}
    obstacles = {g for g in inspector.GetAllGeometryIds(Role.kProximity)
                 if inspector.GetFrameId(g) not in robot and "obstacle" in inspector.GetName(g)}
    if not obstacles:
        return None
    best = np.inf
    for k in range(0, len(q), stride):
        plant.SetPositions(plant_ctx, sim.robot_instance, q[k])
        query = sg.get_query_output_port().Eval(sg_ctx)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.5):
            if (pair.id_A in obstacles) != (pair.id_B in obstacles):
                best = min(best, pair.distance)
    return float(best) if np.isfinite(best) else 0.5
