"""plots.png panels of the locomotion controller (issue #7): the contact schedule planned against
the wheels' measured contact, the MPC's forces against the WBIC's refined ones, and the swing
feet's planned against measured height. Each draws a note instead when the run had no locomotion."""

from __future__ import annotations

import numpy as np

from hybrid_drake.model import kinematics
from hybrid_drake.model.plan_ports import MPC_STATUS, WBIC_COMMAND_SIZE, WBIC_FORCES, FeetPlan
from hybrid_drake.sim.plant_geometry import feet_in_world

LEGS = ("FR", "FL", "HR", "HL")


def _missing(ax, logs, key: str) -> bool:
    if key in logs:
        return False
    ax.set_title("no locomotion controller in this run")
    return True


def contact_schedule_panel(ax, logs, metrics, p) -> None:
    if _missing(ax, logs, "contact_schedule"):
        return
    t, planned, measured = logs["t"], logs["contact_schedule"][:, :4], logs["contacts"][:, :4]
    for i in range(4):
        ax.fill_between(t, i, i + 0.8 * planned[:, i], step="post", alpha=0.35, color="C0",
                        label="planned" if i == 0 else None)
        ax.plot(t, i + 0.4 * measured[:, i], lw=0.7, color="C3", label="measured" if i == 0 else None)
    ax.set_yticks(np.arange(4) + 0.4, LEGS)
    ax.set_title("Contact: planned (S_ref now) vs measured")
    ax.legend(fontsize=7, loc="upper right")


def forces_panel(ax, logs, metrics, p) -> None:
    if _missing(ax, logs, "mpc_forces"):
        return
    t = logs["t"]
    mpc = logs["mpc_forces"][:, :MPC_STATUS].reshape(-1, 4, 3)
    wbic = logs["wbic_command"][:, WBIC_FORCES:WBIC_COMMAND_SIZE].reshape(-1, 4, 3)
    for i, leg in enumerate(LEGS[:2]):
        ax.plot(t, mpc[:, i, 2], lw=0.8, color=f"C{i}", label=f"MPC f_z {leg}")
        ax.plot(t, wbic[:, i, 2], lw=0.8, ls="--", color=f"C{i}", label=f"WBIC f_z {leg}")
    ax.set_ylabel("N")
    ax.set_title("Reaction forces: MPC (5.4) vs WBIC refined (Eq. 3.19)")
    ax.legend(fontsize=7, ncol=2)


def swing_height_panel(ax, logs, metrics, p) -> None:
    if _missing(ax, logs, "feet_plan"):
        return
    t, n = logs["t"], p.config.mpc.horizon_steps
    planned = np.array([FeetPlan.unpack(row, n).p_cmd[:, 2] for row in logs["feet_plan"]])
    nq = 7 + len(p.robot.joint_names)
    measured = feet_in_world(p.robot.leg_geometry, logs["state"][:, :nq], kinematics.touchdown_point)[:, :, 2]
    for i, leg in enumerate(LEGS[:2]):
        ax.plot(t, planned[:, i], lw=0.8, color=f"C{i}", label=f"planned {leg}")
        ax.plot(t, measured[:, i], lw=0.8, ls="--", color=f"C{i}", label=f"measured {leg}")
    ax.set_ylabel("m")
    ax.set_title("Feet height: command (Eq. 5.31) vs true touch-down point")
    ax.legend(fontsize=7, ncol=2)


PANELS = [contact_schedule_panel, forces_panel, swing_height_panel]
