"""Estimator accuracy against ground truth, and the plot of thesis Figure 6.2.

Positions are compared in G, whose origin is on the ground under the robot where it starts
(thesis 4, Coordinate Systems): the true xy at the first sample is subtracted.
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.estimation.kalman import REJECTION_CAUSES
from hybrid_drake.model.estimated_state import CONTACT_POINTS, ESTIMATED_STATE_FIELDS

_P = slice(0, 3)
_V = slice(3, 6)
assert ESTIMATED_STATE_FIELDS[0:6] == ["x", "y", "z", "vx", "vy", "vz"]


def align_truth(true_position: np.ndarray) -> np.ndarray:
    """True positions (N, 3) in G: shifted so the start is at x = y = 0."""
    out = np.array(true_position, dtype=float)
    out[:, :2] -= out[0, :2]
    return out


def _valid(est: np.ndarray) -> np.ndarray:
    """Samples after the estimator's first output (before it, all but the quaternion are zero)."""
    return np.any(est[:, 0:6] != 0.0, axis=1) | np.any(est[:, CONTACT_POINTS] != 0.0, axis=1)


def position_rmse_m(est_position: np.ndarray, true_position: np.ndarray) -> float:
    """RMS of the 3D position error, m."""
    err = np.linalg.norm(est_position - align_truth(true_position), axis=1)
    return float(np.sqrt(np.mean(err**2)))


def velocity_rmse_mps(est_velocity: np.ndarray, true_velocity: np.ndarray) -> float:
    """RMS of the 3D velocity error, m/s."""
    err = np.linalg.norm(est_velocity - true_velocity, axis=1)
    return float(np.sqrt(np.mean(err**2)))


def final_position_error_m(est_position: np.ndarray, true_position: np.ndarray) -> float:
    """3D position error at the last sample, m."""
    return float(np.linalg.norm(est_position[-1] - align_truth(true_position)[-1]))


def estimator_metrics(variant: str, estimated_state: np.ndarray, true_position: np.ndarray,
                      true_velocity: np.ndarray, diagnostics: np.ndarray | None = None) -> dict:
    """metrics.json's `estimator` / `estimator_shadow` entry from logged arrays (N, ESTIMATE_SIZE), (N, 3), (N, 3)."""
    ok = _valid(estimated_state)
    est, p, v = estimated_state[ok], true_position[ok], true_velocity[ok]
    if len(est) == 0:
        return {"variant": variant, "position_rmse_m": None, "velocity_rmse_mps": None,
                "final_position_error_m": None, "rejected_samples": None}
    truth = align_truth(true_position)[ok]
    rejected = int(diagnostics[-1, -1]) if diagnostics is not None and len(diagnostics) else 0
    by_cause = {}
    if diagnostics is not None and len(diagnostics):
        by_cause = {c: int(diagnostics[-1, i]) for i, c in enumerate(REJECTION_CAUSES)}
    return {
        "variant": variant,
        "position_rmse_m": float(np.sqrt(np.mean(np.sum((est[:, _P] - truth) ** 2, axis=1)))),
        "velocity_rmse_mps": velocity_rmse_mps(est[:, _V], v),
        "final_position_error_m": float(np.linalg.norm(est[-1, _P] - truth[-1])),
        "rejected_samples": rejected,
        "rejected_by_cause": by_cause,
        "max_position_error_m": float(np.max(np.linalg.norm(est[:, _P] - truth, axis=1))),
        "samples": int(len(p)),
    }


def plot_estimator_tracking(axes, t: np.ndarray, true_position: np.ndarray, true_velocity: np.ndarray,
                            estimates: dict[str, np.ndarray]) -> None:
    """Figure 6.2: estimated against true position and velocity, one row per variant.

    axes: rows of (position axes, velocity axes), one per variant (e.g. plt.subplots(n, 2)[1]);
    estimates: variant -> (N, ESTIMATE_SIZE) estimated_state logs.
    """
    truth = align_truth(true_position)
    for row, (variant, est) in zip(axes, estimates.items(), strict=False):
        ok = _valid(est)
        ax_p, ax_v = row[0], row[1]
        for i, (name, color) in enumerate((("x", "tab:blue"), ("y", "tab:orange"), ("z", "tab:green"))):
            ax_p.plot(t, truth[:, i], color=color, lw=1.6, alpha=0.45, label=f"{name} true")
            ax_p.plot(t[ok], est[ok, i], color=color, lw=0.9, ls="--", label=f"{name} estimate")
            ax_v.plot(t, true_velocity[:, i], color=color, lw=1.6, alpha=0.45, label=f"v{name} true")
            ax_v.plot(t[ok], est[ok, 3 + i], color=color, lw=0.9, ls="--", label=f"v{name} estimate")
        rmse = float(np.sqrt(np.mean(np.sum((est[ok, 0:3] - truth[ok]) ** 2, axis=1)))) if ok.any() else np.nan
        ax_p.set_title(f"Estimator {variant}: position (RMSE {rmse:.3f} m)")
        ax_v.set_title(f"Estimator {variant}: velocity")
        ax_p.set_ylabel("m")
        ax_v.set_ylabel("m/s")
        for ax in (ax_p, ax_v):
            ax.legend(fontsize=6, ncol=3)


def estimator_entries(logs: dict[str, np.ndarray], nq: int, selected_variant: str) -> dict:
    """metrics.json's `estimator` and `estimator_shadow` from a run's logs (None when not logged).

    Ground truth: the plant state log, position q[4:7] and translational velocity v[3:6] in G.
    """
    other = "baseline" if selected_variant == "wheel_aware" else "wheel_aware"
    out = {}
    for key, variant in (("", selected_variant), ("_shadow", other)):
        est = logs.get(f"estimated_state{key}")
        if est is None or "state" not in logs:
            out[f"estimator{key}"] = None
            continue
        x = logs["state"]
        out[f"estimator{key}"] = estimator_metrics(variant, est, x[:, 4:7], x[:, nq + 3:nq + 6],
                                                   logs.get(f"estimator_diagnostics{key}"))
    return out


def estimator_timing(estimators, root_context) -> dict:
    """timing.estimator_ms_p50 / _p99 of the selected estimator's LeafSystem update in a run."""
    if estimators is None:
        return {}
    p50, p99 = estimators.selected.timing_ms(estimators.selected.GetMyContextFromRoot(root_context))
    return {"estimator_ms_p50": p50, "estimator_ms_p99": p99}


def estimator_panels() -> list:
    """plots.png panels (axes, logs, metrics, prepared) in the manner of Figure 6.2: position and
    velocity, estimated against true, for the selected estimator and its shadow."""
    def panel(key: str, column: int):
        def draw(ax, logs, metrics, prepared) -> None:
            if f"estimated_state{key}" not in logs:
                ax.set_title("estimator not logged")
                return
            nq = 7 + len(prepared.robot.joint_names)
            x = logs["state"]
            variant = (metrics.get(f"estimator{key}") or {}).get("variant", key or "selected")
            axes = [(ax, _Null())] if column == 0 else [(_Null(), ax)]
            plot_estimator_tracking(axes, logs["t"], x[:, 4:7], x[:, nq + 3:nq + 6],
                                    {variant: logs[f"estimated_state{key}"]})
        return draw

    return [panel("", 0), panel("", 1), panel("_shadow", 0), panel("_shadow", 1)]


class _Null:
    """Stands in for the axes a panel does not draw."""

    def plot(self, *args, **kwargs) -> None: ...
    def set_title(self, *args, **kwargs) -> None: ...
    def set_ylabel(self, *args, **kwargs) -> None: ...
    def legend(self, *args, **kwargs) -> None: ...
