"""plots.png panels of the driving assistant (thesis 5.3, issue #11), Figures 6.3 and 6.5 as plots:
the four leg utilities (Eq. 5.36), the swing heights it asks for (Eq. 5.38) against the wheels' true
height, and the contact phase fractions (Eq. 5.39) with the gait period (Eq. 5.40). Each draws a note
instead when the run had no assistant (controller.assistant.enabled false)."""

from __future__ import annotations

from hybrid_drake.app.locomotion_plots import LEGS
from hybrid_drake.model import kinematics
from hybrid_drake.sim.plant_geometry import feet_in_world


def _missing(ax, logs) -> bool:
    if "assistant" in logs:
        return False
    ax.set_title("no driving assistant in this run")
    return True


def utility_panel(ax, logs, metrics, p) -> None:
    if _missing(ax, logs):
        return
    t, a = logs["t"], logs["assistant"]
    for i, leg in enumerate(LEGS):
        ax.plot(t, a[:, i], lw=0.9, color=f"C{i}", label=leg)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("u")
    ax.set_title("Driving assistant: leg utility (Eq. 5.36)")
    ax.legend(fontsize=7, ncol=4, loc="lower left")


def swing_panel(ax, logs, metrics, p) -> None:
    if _missing(ax, logs):
        return
    t, a = logs["t"], logs["assistant"]
    nq = 7 + len(p.robot.joint_names)
    height = feet_in_world(p.robot.leg_geometry, logs["state"][:, :nq], kinematics.touchdown_point)[:, :, 2]
    for i, leg in enumerate(LEGS):
        ax.plot(t, a[:, 4 + i], lw=0.8, ls="--", color=f"C{i}", label=f"z_apex {leg}")
        ax.plot(t, height[:, i], lw=0.8, color=f"C{i}", alpha=0.7, label=f"wheel {leg}")
    ax.set_ylabel("m")
    ax.set_title("Swing height (Eq. 5.38, dashed) vs true wheel bottom")
    ax.legend(fontsize=6, ncol=4, loc="upper left")


def phase_panel(ax, logs, metrics, p) -> None:
    if _missing(ax, logs):
        return
    t, a = logs["t"], logs["assistant"]
    for i, leg in enumerate(LEGS):
        ax.plot(t, a[:, 8 + i], lw=0.8, color=f"C{i}", label=f"phi_c {leg}")
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("contact fraction")
    twin = ax.twinx()
    twin.plot(t, a[:, 16], lw=1.0, color="k", ls=":", label="T")
    twin.set_ylabel("gait period T (s)")
    ax.set_title("Contact fraction (Eq. 5.39) and gait period (Eq. 5.40, dotted)")
    ax.legend(fontsize=7, ncol=4, loc="lower left")


PANELS = [utility_panel, swing_panel, phase_panel]
