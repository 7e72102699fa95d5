"""plots.png of every run: one figure, a panel per question people ask of a run.

Panels are functions (axes, logs, metrics, prepared) in PANELS; a feature adds its own.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hybrid_drake.app.metrics import quat_to_rpy  # noqa: E402
from hybrid_drake.model.commands import ModifiedCommand  # noqa: E402

LEGS = ("FR", "FL", "HR", "HL")


def _base(ax, logs, metrics, p) -> None:
    t, q = logs["t"], logs["state"]
    ax.plot(t, q[:, 6], label="base height (true)")
    ax.axhline(0.12, color="r", lw=0.8, ls="--", label="fall threshold")
    ax.set_ylabel("m")
    ax.set_title("Base height")
    ax.legend(fontsize=7)


def _velocity(ax, logs, metrics, p) -> None:
    t, x = logs["t"], logs["state"]
    nq = 7 + len(p.robot.joint_names)
    yaw = quat_to_rpy(x[:, :4])[:, 2]
    vx = np.cos(yaw) * x[:, nq + 3] + np.sin(yaw) * x[:, nq + 4]
    cmd = ModifiedCommand(logs["modified_command"].T)
    ax.plot(t, vx, label="forward velocity (true)")
    ax.plot(t, cmd.v_drive_x + cmd.v_step_x, "--", label="command (input modifier)")
    ax.set_ylabel("m/s")
    ax.set_title("Velocity tracking")
    ax.legend(fontsize=7)


def _path(ax, logs, metrics, p) -> None:
    q = logs["state"]
    ax.plot(q[:, 4], q[:, 5])
    for ob in p.scenario.terrain.obstacles:
        cx, cy, _ = ob.center
        sx, sy, _ = ob.size
        ax.add_patch(plt.Rectangle((cx - sx / 2, cy - sy / 2), sx, sy, color="tab:orange", alpha=0.5))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Path ({metrics['distance_m']:.2f} m)")


def _tilt(ax, logs, metrics, p) -> None:
    rpy = np.degrees(quat_to_rpy(logs["state"][:, :4]))
    ax.plot(logs["t"], rpy[:, 0], label="roll")
    ax.plot(logs["t"], rpy[:, 1], label="pitch")
    ax.set_ylabel("deg")
    ax.set_title("Body tilt")
    ax.legend(fontsize=7)


def _wheels(ax, logs, metrics, p) -> None:
    for i, leg in enumerate(LEGS):
        ax.plot(logs["t"], logs["wheel_velocity"][:, i], lw=0.8, label=f"{leg} (Hall PLL)")
    ax.set_ylabel("rad/s")
    ax.set_title("Wheel speeds (encoders)")
    ax.legend(fontsize=7, ncol=2)


def _torques(ax, logs, metrics, p) -> None:
    tau = logs["net_actuation"]
    names = p.robot.joint_names
    for _j, joint in enumerate(("abad", "hip", "knee", "wheel")):
        cols = [k for k, n in enumerate(names) if n.endswith(joint)]
        ax.plot(logs["t"], np.max(np.abs(tau[:, cols]), axis=1), lw=0.8, label=f"max |tau| {joint}")
    ax.set_ylabel("N m")
    ax.set_title("Joint torques (plant, after limits)")
    ax.legend(fontsize=7, ncol=2)


def _contacts(ax, logs, metrics, p) -> None:
    c = logs["contacts"][:, :4]
    for i, _leg in enumerate(LEGS):
        ax.fill_between(logs["t"], i, i + 0.8 * c[:, i], step="post", alpha=0.7)
    ax.set_yticks(np.arange(4) + 0.4, LEGS)
    ax.set_title(f"Wheel contact (swings: {metrics['swings']['total']})")


Panel = Callable[..., None]
PANELS: list[Panel] = [_base, _velocity, _path, _tilt, _wheels, _torques, _contacts]


def save_plots(logs: dict, metrics: dict, prepared, path: Path, extra: list[Panel] | None = None) -> None:
    panels = PANELS + list(extra or [])
    cols = 2
    rows = (len(panels) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(12, 3.0 * rows), squeeze=False)
    for ax, panel in zip(axes.ravel(), panels, strict=False):
        panel(ax, logs, metrics, prepared)
        if ax.get_xlabel() == "":
            ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    fig.suptitle(f"{metrics['scenario']}: {'FELL' if metrics['fell'] else 'ok'}, "
                 f"{metrics['distance_m']:.2f} m, {metrics['realtime_factor'] or 0:.1f}x realtime")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
