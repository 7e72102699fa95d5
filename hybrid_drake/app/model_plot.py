"""`hybrid-drake plot-model`: the time-varying model of the MPC over one gait cycle (thesis Figure 6.6).

For each gait of Figure 6.6 (trot, bound, pronk, pace) at a stepping velocity of 0.4 m/s, the
planner chain of the scenario's controller runs open loop, without the plant: the trajectory and
contact planner (5.1.2-5.1.3, `planner_tick`) at the planner rate and the footstep planner (5.2,
`footstep_tick`) at the WBIC rate, fed a fixed modified command (5.1.1) and an estimate that follows
the plan (the body on the planned state command, the wheels on the feet command). Once the gait has
settled, one plan's horizon (N dt = one gait cycle: X_ref, S_ref and P_ref) goes through the
whole-body kinematic model of 5.4.1 (`mpc_whole_body.WholeBodyKernel`) exactly as the MPC calls it: the
effective mass m_k, the composite inertia B_I_k and the CoM offset p_k^CoM in B, the inputs of the
time-varying dynamics of Eq. 5.41-5.47.

Outputs in the folder: model.png (rows as in Figure 6.6: effective mass, I_xx, CoM x/y/z in B, the
right feet's x and z relative to the body in B; one column per gait) and model.json (the numbers).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hybrid_drake.config.controller_config import ControllerConfig  # noqa: E402
from hybrid_drake.config.typed_yaml import ConfigError  # noqa: E402
from hybrid_drake.control.mpc import ContactMass  # noqa: E402
from hybrid_drake.control.mpc_whole_body import WholeBodyKernel  # noqa: E402
from hybrid_drake.model.commands import (  # noqa: E402
    GAIT_NAMES,
    MODIFIED_COMMAND_SIZE,
    ModifiedCommand,
)
from hybrid_drake.model.estimated_state import (  # noqa: E402
    ANGULAR_VELOCITY_B,
    ANGULAR_VELOCITY_G,
    CONTACT_POINTS,
    POSITION,
    QUATERNION,
    RPY,
    VELOCITY,
    initial_estimate,
)
from hybrid_drake.model.plan_ports import BodyPlan, FeetPlan  # noqa: E402
from hybrid_drake.model.robot_model import RobotModel  # noqa: E402
from hybrid_drake.model.rotations import rotation_rpy_batch as rotation_rpy  # noqa: E402
from hybrid_drake.planning.footstep_kernels import (  # noqa: E402
    footstep_state_size,
    footstep_tick,
    plan_origin,
    shoulders,
)
from hybrid_drake.planning.swing_kernels import (  # noqa: E402
    pack_footstep_config,
)
from hybrid_drake.planning.trajectory_contact_system import PLANNER_STATE_SIZE, planner_tick  # noqa: E402

FIGURE_GAITS = ("trot", "bound", "pronk", "pace")  # the columns of Figure 6.6
STEP_VELOCITY = 0.4  # m/s forward, Figure 6.6
SETTLE_CYCLES = 3  # gait cycles before the plan is taken
RIGHT_FEET = {"FR": 0, "HR": 2}  # leg order FR, FL, HR, HL


@dataclass
class GaitModel:
    """The whole-body model (5.4.1) over one plan's horizon for one gait, N steps of dt."""

    gait: str
    t_plan: float  # s, when the plan was made (open-loop time since the start)
    dt: float  # s, the horizon's step; N dt is one gait cycle
    s_ref: np.ndarray  # (N, 4) planned contacts S_ref
    mass: np.ndarray  # (N,) effective mass m_k, kg
    inertia: np.ndarray  # (N, 3, 3) composite inertia about the CoM in B, kg m^2
    com: np.ndarray  # (N, 3) CoM offset from the body origin in B, m
    feet_b: np.ndarray  # (N, 4, 3) planned feet P_ref relative to the body origin, in B, m

    def to_json(self) -> dict:
        n = len(self.mass)
        ixx = self.inertia[:, 0, 0]
        out = {"t_plan_s": self.t_plan, "dt_s": self.dt, "cycle_s": n * self.dt,
               "t_s": (self.dt * np.arange(n)).tolist(), "s_ref": self.s_ref.tolist(),
               "mass_kg": self.mass.tolist(), "ixx_kgm2": ixx.tolist(),
               "inertia_diag_kgm2": np.diagonal(self.inertia, axis1=1, axis2=2).tolist(),
               "com_b_m": self.com.tolist(),
               "feet_b_m": {leg: self.feet_b[:, i, :].tolist() for leg, i in RIGHT_FEET.items()},
               "range": {"mass_kg": _range(self.mass), "ixx_kgm2": _range(ixx),
                         "com_b_m": {a: _range(self.com[:, i]) for i, a in enumerate("xyz")}}}
        return out


def _range(v: np.ndarray) -> list[float]:
    return [float(np.min(v)), float(np.max(v))]


def _quaternion(rpy: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of G_R_B = Rz(yaw) Ry(pitch) Rx(roll) (Eq. 4.1)."""
    cr, sr = math.cos(rpy[0] / 2), math.sin(rpy[0] / 2)
    cp, sp = math.cos(rpy[1] / 2), math.sin(rpy[1] / 2)
    cy, sy = math.cos(rpy[2] / 2), math.sin(rpy[2] / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def following_estimate(plan: BodyPlan, t: float, feet_g: np.ndarray) -> np.ndarray:
    """An estimated_state that follows the plan: the body on the state command (Eq. 5.15) t - t_plan
    after the plan, the wheels' contact points on the feet command feet_g (4, 3) in G (Eq. 5.31)."""
    theta0, p0, theta_dot, p_dot = plan_origin(plan.pack(), plan.x_ref.shape[0])
    tau = max(0.0, t - plan.t_plan)
    est = initial_estimate()
    rpy = theta0 + theta_dot * tau
    est[POSITION], est[VELOCITY], est[RPY] = p0 + p_dot * tau, p_dot, rpy
    est[QUATERNION] = _quaternion(rpy)
    est[ANGULAR_VELOCITY_G] = theta_dot  # level body: omega = theta_dot (Eq. 4.3 at zero roll and pitch)
    est[ANGULAR_VELOCITY_B] = rotation_rpy(rpy).T @ theta_dot
    est[CONTACT_POINTS] = feet_g.ravel()
    return est


def gait_command(gait: str, v_step: float) -> np.ndarray:
    """A settled modified command (5.1.1): the gait at its table's character, stepping forward."""
    cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    cmd.gait, cmd.gait_character, cmd.behavior = GAIT_NAMES.index(gait), 0.5, 0.0
    cmd.v_step_x = v_step
    return cmd[:]


def gait_model(robot: RobotModel, cfg: ControllerConfig, gait: str, v_step: float = STEP_VELOCITY,
               settle_cycles: int = SETTLE_CYCLES, whole_body: WholeBodyKernel | None = None) -> GaitModel:
    """Runs planner and footstep planner open loop for `gait`; returns the 5.4.1 model of the first plan
    made after `settle_cycles` gait cycles at which the front right leg touches down (or, for a gait
    where it never swings, the first plan after them)."""
    n = cfg.mpc.horizon_steps
    dt_p, dt_w = 1.0 / cfg.rates.planner_hz, 1.0 / cfg.rates.wbic_hz
    p_sh, fc = np.ascontiguousarray(shoulders(robot.leg_geometry)), pack_footstep_config(cfg.footstep)
    h = robot.params.default_height
    wb = whole_body or WholeBodyKernel(robot)
    command = gait_command(gait, v_step)
    assist = np.concatenate([np.full(4, cfg.footstep.swing_height), np.zeros(12)])
    feet_g = p_sh.copy()
    feet_g[:, 2] = 0.0  # wheels on flat ground under the shoulders
    est = initial_estimate()
    est[POSITION] = [0.0, 0.0, h]
    est[CONTACT_POINTS] = feet_g.ravel()
    p_state, f_state = np.zeros(PLANNER_STATE_SIZE), np.zeros(footstep_state_size(n))
    plan, chosen, prev_fr, i_p, i_w = None, None, 1.0, 0, 0
    t_settle, t_end = None, None
    while True:
        t_p, t_w = i_p * dt_p, i_w * dt_w
        if t_p <= t_w + 1e-12:  # planner first at a tie (the stagger of diagrams/locomotion.py)
            if plan is not None:
                est = following_estimate(plan, t_p, feet_g)
            p_state, plan = planner_tick(cfg.planner, n, h, p_state, command, est, dt_p, t_p)
            i_p += 1
            if t_settle is None:
                t_settle = settle_cycles * n * plan.dt
                t_end = t_settle + 2.0 * n * plan.dt
            if chosen is None and t_p >= t_settle and (plan.contact[0] > prev_fr or t_p >= t_end):
                chosen = plan
            prev_fr = plan.contact[0]
            continue
        est = following_estimate(plan, t_w, feet_g)
        f_state, out = footstep_tick(fc, p_sh, f_state, plan.pack(), est, assist, n, t_w, dt_w, np.zeros((4, 3)),
                                     False, np.zeros(3))
        feet = FeetPlan.unpack(out, n)
        feet_g = feet.p_cmd.copy()
        i_w += 1
        if chosen is not None:  # the first footstep tick after the chosen plan computed its P_ref
            break
    theta0 = plan_origin(chosen.pack(), n)[0]
    theta = np.vstack([theta0[None, :], chosen.x_ref[:-1, 0:3]])  # as Mpc.dynamics: step k from its start
    model = wb.compute(theta, np.require(feet.p_ref, float, ("C", "W")), np.require(chosen.s_ref, float, ("C", "W")))
    feet_b = np.einsum("nji,nlj->nli", model.R, feet.p_ref)
    return GaitModel(gait, chosen.t_plan, chosen.dt, chosen.s_ref.copy(), model.mass.copy(),
                     model.inertia.copy(), model.com.copy(), feet_b)


def save_model_plot(models: list[GaitModel], path: Path, title: str) -> None:
    """model.png: the rows of Figure 6.6 (mass, I_xx, CoM x/y/z, right feet x/z), a column per gait,
    rows on a shared scale; legs' planned swings shaded (FR orange, HR blue)."""
    fig, axes = plt.subplots(4, len(models), figsize=(3.2 * len(models), 9.5), sharey="row", squeeze=False)
    for col, gm in enumerate(models):
        n = len(gm.mass)
        t, t_end = gm.dt * np.arange(n), gm.dt * np.arange(n + 1)  # step k holds over [k dt, (k + 1) dt)
        ax = axes[:, col]
        ax[0].step(t_end, np.append(gm.mass, gm.mass[-1]), where="post", color="k")
        ax[1].step(t_end, np.append(gm.inertia[:, 0, 0], gm.inertia[-1, 0, 0]), where="post", color="tab:purple")
        for i, (axis, color) in enumerate(zip("xyz", ("tab:blue", "tab:green", "tab:red"), strict=True)):
            ax[2].plot(t, gm.com[:, i] * 1e3, color=color, label=f"CoM {axis}")
        for leg, colors in (("FR", ("tab:orange", "olive")), ("HR", ("tab:blue", "darkblue"))):
            i = RIGHT_FEET[leg]
            ax[3].plot(t, gm.feet_b[:, i, 0], color=colors[0], label=f"{leg} x")
            ax[3].plot(t, gm.feet_b[:, i, 2], color=colors[1], label=f"{leg} z")
        for a in ax:
            for leg, color in (("FR", "tab:orange"), ("HR", "tab:blue")):
                swing = gm.s_ref[:, RIGHT_FEET[leg]] < 0.5
                a.fill_between(t_end, 0, 1, where=np.append(swing, swing[-1]), step="post", color=color,
                               alpha=0.08, transform=a.get_xaxis_transform())
            a.grid(alpha=0.3)
            a.set_xlim(0.0, t_end[-1])
        ax[0].set_title(gm.gait)
        ax[3].set_xlabel("t in cycle (s)")
    axes[0, 0].set_ylabel("effective mass (kg)")
    axes[1, 0].set_ylabel("I_xx (kg m²)")
    axes[2, 0].set_ylabel("CoM in B (mm)")
    axes[3, 0].set_ylabel("right feet in B (m)")
    axes[2, -1].legend(fontsize=7)
    axes[3, -1].legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_model(scenario: str | Path, out: str | Path | None = None, overrides: list[str] | tuple[str, ...] = (),
               gaits: tuple[str, ...] = FIGURE_GAITS, v_step: float = STEP_VELOCITY) -> Path:
    """Figure 6.6 for the scenario's robot and controller config: writes model.png and model.json into
    `out` (default out/<scenario name>/) and returns the folder. Raises ConfigError on bad input."""
    from hybrid_drake.app.run import prepare

    p = prepare(scenario, overrides)
    folder = Path(out) if out is not None else Path("out") / p.scenario.name
    if folder.exists() and not folder.is_dir():
        raise ConfigError(folder, "--out", "is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(folder, "--out", f"cannot create the folder: {err.strerror or err}") from None
    wb, masses = WholeBodyKernel(p.robot), ContactMass(p.robot)
    models = [gait_model(p.robot, p.config, g, v_step, whole_body=wb) for g in gaits]
    data = {"scenario": p.scenario.name, "robot": p.robot.name, "step_velocity_mps": v_step,
            "horizon_steps": p.config.mpc.horizon_steps, "total_mass_kg": masses.total_mass,
            "wheel_mass_kg": masses.wheel_mass.tolist(), "swing_height_m": p.config.footstep.swing_height,
            "legs": ["FR", "FL", "HR", "HL"], "gaits": {gm.gait: gm.to_json() for gm in models}}
    (folder / "model.json").write_text(json.dumps(data, indent=1, allow_nan=False))
    save_model_plot(models, folder / "model.png",
                    f"{p.scenario.name}: time-varying model over one gait cycle at {v_step} m/s "
                    f"(Figure 6.6, 5.4.1); total mass {masses.total_mass:.2f} kg")
    return folder
