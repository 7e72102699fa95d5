"""metrics.json of DESIGN.md, computed from a run's logs (plain arrays in, dict out)."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np

from hybrid_drake.config.scenario import Expect

FALL_HEIGHT_M = 0.12  # DESIGN.md: base below 0.12 m ...
FALL_TILT_DEG = 60.0  # ... or |roll| / |pitch| above 60 deg at any time
SPEED_SETTLE_S = 0.5  # s after the filtered command reaches the user's: the wheel loop settles in ~0.1 s


def quat_to_rpy(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions -> (N, 3) roll, pitch, yaw (Eq. 4.1 convention, R = Rz Ry Rx)."""
    w, x, y, z = quat_wxyz.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def base_metrics(t: np.ndarray, q: np.ndarray, v: np.ndarray, t_settled: float) -> dict[str, Any]:
    """Fall, distance, pose and tilt from the floating-base state (q: quat wxyz, xyz first; v: w, v in W).

    The fall check covers the whole run (the rest pose sits above the 0.12 m threshold); the
    tilt maximum starts at t_settled, after the stand-up.
    """
    rpy = quat_to_rpy(q[:, :4])
    xyz = q[:, 4:7]
    after = t >= t_settled
    tilt = np.degrees(np.max(np.abs(rpy[:, :2]), axis=1))
    fell = bool(np.any((xyz[:, 2] < FALL_HEIGHT_M) | (tilt > FALL_TILT_DEG)))
    return {
        "fell": fell,
        "distance_m": float(np.sum(np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1))),
        "final_base_xyz": xyz[-1].tolist(),
        "final_yaw_rad": float(rpy[-1, 2]),
        "max_tilt_deg": float(np.max(tilt[after])) if np.any(after) else float(np.max(tilt)),
    }


def velocity_tracking_rmse(t: np.ndarray, q: np.ndarray, v: np.ndarray, v_cmd_yaw: np.ndarray,
                           t_settled: float) -> float | None:
    """RMSE between the commanded (filtered, yaw-frame) velocity and the true one, after stand-up."""
    after = t >= t_settled
    if not np.any(after):
        return None
    yaw = quat_to_rpy(q[:, :4])[:, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    v_w = v[:, 3:5]
    v_yaw = np.stack([c * v_w[:, 0] + s * v_w[:, 1], -s * v_w[:, 0] + c * v_w[:, 1]], axis=1)
    err = v_yaw[after] - v_cmd_yaw[after]
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def yaw_rate_tracking_rmse(t: np.ndarray, v: np.ndarray, yaw_rate_cmd: np.ndarray, t_settled: float) -> float | None:
    """RMSE between the commanded (filtered) yaw rate and the body's true one (w_z in G), after stand-up."""
    after = t >= t_settled
    if not np.any(after):
        return None
    return float(np.sqrt(np.mean((v[after, 2] - yaw_rate_cmd[after]) ** 2)))


def pose_errors(t: np.ndarray, q: np.ndarray, x_cmd: np.ndarray, pose_rates: np.ndarray, t_settled: float,
                settle_s: float = 1.0) -> dict[str, float | None]:
    """Pose tracking (thesis 4, Figure 4.2): over every stretch where the pose offsets have stood still
    (their rates zero) for `settle_s`, the mean |error| of roll, pitch, yaw and height against the
    state command x_cmd (Eq. 5.15: track + pose); the worst stretch and axis. x_cmd (N, 18)."""
    rpy = quat_to_rpy(q[:, :4])
    still = np.all(pose_rates == 0.0, axis=1) & (t >= t_settled)
    last_move = np.maximum.accumulate(np.where(~still, t, -np.inf))
    ok = still & (t - last_move >= settle_s) & (t - t_settled >= settle_s)
    if not np.any(ok):
        return {"max_angle_error_deg": None, "max_height_error_m": None}
    ang = np.angle(np.exp(1j * (rpy - x_cmd[:, 0:3])))
    dz = q[:, 6] - x_cmd[:, 5]
    # Stretches: runs of consecutive ok samples.
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    worst_a, worst_h = 0.0, 0.0
    for a, b in zip(edges[0::2], edges[1::2], strict=True):
        worst_a = max(worst_a, float(np.degrees(np.max(np.abs(np.mean(ang[a:b], axis=0))))))
        worst_h = max(worst_h, float(abs(np.mean(dz[a:b]))))
    return {"max_angle_error_deg": worst_a, "max_height_error_m": worst_h}


def speed_error_pct(t: np.ndarray, q: np.ndarray, v: np.ndarray, user_vx: np.ndarray,
                    filtered_vx: np.ndarray) -> float | None:
    """Signed error (%) of the mean forward speed (yaw frame) against the user's forward speed
    command, over the last stretch where that command is constant and non-zero, from
    SPEED_SETTLE_S after the filtered command (Eq. 5.2) has reached it to the end of the stretch.
    None when there is no such stretch or it never settles."""
    changes = np.flatnonzero(np.diff(user_vx) != 0.0) + 1
    start = int(changes[-1]) if len(changes) else 0
    target = float(user_vx[-1])
    if target == 0.0:
        return None
    reached = np.flatnonzero(np.abs(filtered_vx[start:] - target) < 1e-9)
    if not len(reached):
        return None
    window = t >= t[start + reached[0]] + SPEED_SETTLE_S
    if np.count_nonzero(window) < 2:
        return None
    yaw = quat_to_rpy(q[window, :4])[:, 2]
    forward = np.cos(yaw) * v[window, 3] + np.sin(yaw) * v[window, 4]
    return float(100.0 * (np.mean(forward) - target) / abs(target))


def swing_counts(contact: np.ndarray, dt: float, min_air_s: float = 0.02) -> dict[str, Any]:
    """Lift-offs per wheel: contact -> no contact lasting at least min_air_s (ignores chatter)."""
    per_leg = []
    need = max(1, int(round(min_air_s / dt)))
    for leg in range(contact.shape[1]):
        c = contact[:, leg] > 0.5
        count, air, was_down = 0, 0, bool(c[0])
        for touching in c:
            if touching:
                if air >= need and was_down:
                    count += 1
                air, was_down = 0, True
            else:
                air += 1
        if air >= need and was_down:
            count += 1
        per_leg.append(count)
    return {"per_leg": per_leg, "total": int(sum(per_leg))}


def work(tau: np.ndarray, qdot: np.ndarray, dt: float, wheel_mask: np.ndarray) -> dict[str, float]:
    """Sum of |tau * qdot| dt over leg joints and over wheels."""
    p = np.abs(tau * qdot) * dt
    return {"legs": float(np.sum(p[:, ~wheel_mask])), "wheels": float(np.sum(p[:, wheel_mask]))}


def track_error(t: np.ndarray, q: np.ndarray, v_cmd_yaw: np.ndarray, yaw_rate_cmd: np.ndarray, t_settled: float,
                t_recovered: float | None) -> dict[str, float | None]:
    """Cross-track error (m) of the base against the commanded path: the filtered command (yaw frame
    velocity v_cmd_yaw (N, 2), yaw rate (N,)) integrated from the true pose at t_settled. `max_m` over
    the run after t_settled; `recovered_m` from t_recovered on (null without one or past the end).
    Along-track lag is left out: a slower speed is speed error, not a lost track."""
    after = np.flatnonzero(t >= t_settled)
    if len(after) < 2:
        return {"max_m": None, "recovered_m": None}
    i0 = int(after[0])
    ts, xy = t[i0:], q[i0:, 4:6]
    dt = np.diff(ts, prepend=ts[0])
    yaw_ref = float(quat_to_rpy(q[i0:i0 + 1, :4])[0, 2]) + np.cumsum(yaw_rate_cmd[i0:] * dt)
    c, s = np.cos(yaw_ref), np.sin(yaw_ref)
    v = v_cmd_yaw[i0:]
    ref = xy[0] + np.cumsum(np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1) * dt[:, None],
                            axis=0)
    err = np.abs(-s * (xy[:, 0] - ref[:, 0]) + c * (xy[:, 1] - ref[:, 1]))
    late = ts >= t_recovered if t_recovered is not None else np.zeros(len(ts), dtype=bool)
    return {"max_m": float(np.max(err)), "recovered_m": float(np.max(err[late])) if np.any(late) else None}


def assistant_metrics(t: np.ndarray, log: np.ndarray | None, t_settled: float) -> dict[str, float] | None:
    """metrics.json `assistant` from its logged output (planning/driving_assistant.py ASSISTANT_LOG_SIZE):
    the smallest leg utility (also per leg), the mean gait period, the highest swing height (also per
    leg) and the longest swing fraction phi_cbar per leg (Eq. 5.39) after t_settled; null when the
    assistant is off."""
    if log is None or not np.any(t >= t_settled):
        return None
    a = log[t >= t_settled]
    return {"min_utility": float(np.min(a[:, 0:4])), "min_utility_per_leg": np.min(a[:, 0:4], axis=0).tolist(),
            "mean_gait_period_s": float(np.mean(a[:, 16])), "max_swing_height_m": float(np.max(a[:, 4:8])),
            "max_swing_height_per_leg_m": np.max(a[:, 4:8], axis=0).tolist(),
            "max_swing_fraction_per_leg": np.max(a[:, 12:16], axis=0).tolist()}


def percentiles_ms(samples_s: list[float]) -> tuple[float | None, float | None]:
    if not samples_s:
        return None, None
    a = np.asarray(samples_s) * 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


# expect key -> (metrics path, comparison)
def _jump_count(metrics: dict) -> int:
    return int((metrics.get("jump") or {}).get("count", 0))


def _smallest(values: list) -> float | None:
    kept = [v for v in values if v is not None]
    return min(kept) if kept else None


def _largest(values: list) -> float | None:
    kept = [v for v in values if v is not None]
    return max(kept) if kept else None


_CHECKS = {
    "fell": (("fell",), "eq"),
    "min_distance_m": (("distance_m",), "ge"),
    "max_distance_m": (("distance_m",), "le"),
    "max_tilt_deg": (("max_tilt_deg",), "le"),
    "max_velocity_tracking_rmse_mps": (("velocity_tracking_rmse_mps",), "le"),
    "max_speed_error_pct": (("speed_error_pct", abs), "le"),
    "max_estimator_position_rmse_m": (("estimator", "position_rmse_m"), "le"),
    "max_final_base_height_m": (("final_base_xyz", 2), "le"),
    "min_final_base_height_m": (("final_base_xyz", 2), "ge"),
    "max_yaw_rate_rmse_radps": (("yaw_rate_tracking_rmse_radps",), "le"),
    "max_pose_angle_error_deg": (("pose_tracking", "max_angle_error_deg"), "le"),
    "max_pose_height_error_m": (("pose_tracking", "max_height_error_m"), "le"),
    "min_final_yaw_rad": (("final_yaw_rad",), "ge"),
    "max_final_yaw_rad": (("final_yaw_rad",), "le"),
    "max_final_abs_y_m": (("final_base_xyz", 1, abs), "le"),
    "max_estimator_to_shadow_rmse_ratio": (("estimator_rmse_ratio",), "le"),
    "max_faults": (("faults", len), "le"),
    "min_faults": (("faults", len), "ge"),
    "min_obstacle_contact_s": (("obstacle_contact_s",), "ge"),
    "max_swings": (("swings", "total"), "le"),
    "min_swings": (("swings", "total"), "ge"),
    "max_leg_work_j": (("work_j", "legs"), "le"),
    "max_track_error_m": (("track_error_m", "max_m"), "le"),
    "max_recovered_track_error_m": (("track_error_m", "recovered_m"), "le"),
    "max_min_utility": (("assistant", "min_utility"), "le"),
    "min_min_utility": (("assistant", "min_utility"), "ge"),
    "max_swing_height_m": (("assistant", "max_swing_height_m"), "le"),
    "min_swing_height_m": (("assistant", "max_swing_height_m"), "ge"),
    "min_jump_count": ((_jump_count,), "ge"),
    "max_jump_count": ((_jump_count,), "le"),
    "min_jump_rise_ratio": (("jump", "rise_ratio", _smallest), "ge"),
    "max_landing_tilt_deg": (("jump", "landing_tilt_deg", _largest), "le"),
    "min_clearance_m": (("jump", "min_clearance_m"), "ge"),
    "min_speed_retained": (("jump", "speed_retained"), "ge"),
    "max_min_utility_fr": (("assistant", "min_utility_per_leg", 0), "le"),
    "min_swing_height_fr_m": (("assistant", "max_swing_height_per_leg_m", 0), "ge"),
    "min_swings_fr": (("swings", "per_leg", 0), "ge"),
}


def _lookup(metrics: dict, path: tuple) -> Any:
    value: Any = metrics
    for key in path:
        if value is None:
            return None
        value = key(value) if callable(key) else value[key]
    return value


def check_expect(expect: Expect, metrics: dict) -> list[str]:
    """The failed checks of a scenario's `expect`, each as one readable line."""
    failures = []
    for f in fields(expect):
        want = getattr(expect, f.name)
        if want is None:
            continue
        path, op = _CHECKS[f.name]
        got = _lookup(metrics, path)
        ok = got is not None and not (isinstance(got, float) and math.isnan(got)) and (
            got == want if op == "eq" else got >= want if op == "ge" else got <= want)
        if not ok:
            sign = {"eq": "==", "ge": ">=", "le": "<="}[op]
            failures.append(f"expect.{f.name}: wanted {sign} {want}, got {got}")
    return failures
