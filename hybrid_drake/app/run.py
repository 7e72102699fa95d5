"""`hybrid-drake run`: simulate a scenario, then write metrics, logs, plots and a replay."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from tqdm import tqdm

from hybrid_drake.app import jump_metrics as jm
from hybrid_drake.app import metrics as m
from hybrid_drake.app.assistant_plots import PANELS as ASSISTANT_PANELS
from hybrid_drake.app.estimator_metrics import estimator_entries, estimator_panels, estimator_timing
from hybrid_drake.app.locomotion_plots import PANELS as LOCOMOTION_PANELS
from hybrid_drake.app.outputs import package_version, staged_output, write_json
from hybrid_drake.app.plots import save_plots
from hybrid_drake.app.replay_camera import replay_html
from hybrid_drake.config.controller_config import ControllerConfig
from hybrid_drake.config.resources import find_scenario
from hybrid_drake.config.scenario import Scenario, load_scenario
from hybrid_drake.diagrams.simulation import Simulation, build_simulation
from hybrid_drake.model.commands import ModifiedCommand, UserCommand
from hybrid_drake.model.plan_ports import BodyPlan
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.sim.plant import initial_state

PROGRESS_CHUNK_S = 0.05


@dataclass
class Prepared:
    scenario: Scenario
    robot: RobotModel
    config: ControllerConfig
    source: Path


@dataclass
class RunResult:
    out_dir: Path
    metrics: dict
    failures: list[str] = field(default_factory=list)


def prepare(scenario: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Prepared:
    """Loads and validates everything a run needs; raises ConfigError on bad input."""
    path = find_scenario(scenario)
    sc = load_scenario(path, overrides)
    robot = RobotModel.load(sc.robot)
    return Prepared(sc, robot, sc.controller, path)


def make_simulator(sim: Simulation, robot: RobotModel) -> Simulator:
    simulator = Simulator(sim.diagram)
    context = simulator.get_mutable_context()
    initial_state(sim.plant, sim.plant.GetMyMutableContextFromRoot(context), robot)
    simulator.Initialize()
    return simulator


def advance(simulator: Simulator, duration: float, progress: bool, label: str) -> float:
    """Advances to `duration` in chunks with a progress bar in simulated seconds; returns wall time."""
    start = time.perf_counter()
    steps = int(np.ceil(duration / PROGRESS_CHUNK_S))
    with tqdm(total=round(duration, 3), unit="sim s", desc=label, disable=not progress,
              bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}{postfix}]") as bar:
        for k in range(1, steps + 1):
            t = min(duration, k * PROGRESS_CHUNK_S)
            simulator.AdvanceTo(t)
            bar.set_postfix_str(f"{t / (time.perf_counter() - start):.1f}x realtime", refresh=False)
            bar.update(round(t, 3) - bar.n)  # tqdm throttles the redraws itself
    return time.perf_counter() - start


def collect_logs(sim: Simulation, context) -> dict[str, np.ndarray]:
    """Every logged signal's samples, plus their common time base `t`."""
    return sim.log.collect(context)


def compute_metrics(p: Prepared, logs: dict[str, np.ndarray], wall_s: float, fault_table=None) -> dict:
    sc, robot, cfg = p.scenario, p.robot, p.config
    t = logs["t"]
    nq = 7 + len(robot.joint_names)  # floating base (quaternion, xyz) + one angle per joint
    q, v = logs["state"][:, :nq], logs["state"][:, nq:]
    settled = cfg.hold.stand_up_duration
    cmd = ModifiedCommand(logs["modified_command"].T)
    v_cmd = np.stack([cmd.v_drive_x + cmd.v_step_x, cmd.v_drive_y + cmd.v_step_y], axis=1)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    wheel_mask = np.array([n.endswith("wheel") for n in robot.joint_names])
    out = {
        "scenario": sc.name,
        "sim_time_s": float(sc.duration),
        "wall_time_s": wall_s,
        "realtime_factor": sc.duration / wall_s if wall_s > 0 else None,
        **m.base_metrics(t, q, v, settled),
        "velocity_tracking_rmse_mps": m.velocity_tracking_rmse(t, q, v, v_cmd, settled),
        "yaw_rate_tracking_rmse_radps": m.yaw_rate_tracking_rmse(t, v, cmd.v_yaw, settled),
        "pose_tracking": pose_tracking(logs, q, cmd, settled, cfg.mpc.horizon_steps),
        "speed_error_pct": m.speed_error_pct(t, q, v, UserCommand(logs["user_command"].T).drive_vx, cmd.v_drive_x),
        **estimator_entries(logs, nq, sc.estimator.variant),
        "swings": m.swing_counts(logs["contacts"][:, :4], dt),
        "obstacle_contact_s": float(np.sum(logs["contacts"][:, 4]) * dt),
        "max_base_height_m": float(np.max(q[:, 6])),
        "work_j": m.work(logs["net_actuation"], v[:, 6:], dt, wheel_mask),
        "jump": None,
        "track_error_m": m.track_error(t, q, v_cmd, cmd.v_yaw, settled, recovered_after(sc)),
        "assistant": m.assistant_metrics(t, logs.get("assistant"), settled),
        "timing": {"mpc_ms_p50": None, "mpc_ms_p99": None, "wbic_ms_p50": None, "wbic_ms_p99": None,
                   "estimator_ms_p50": None},
        "rates_hz": {"mpc": cfg.rates.mpc_hz, "wbic": cfg.rates.wbic_hz, "estimator": cfg.rates.estimator_hz},
        "faults": faults_entries(fault_table, logs),
    }
    return out


def add_jump_metrics(metrics: dict, p: Prepared, sim: Simulation, logs: dict[str, np.ndarray], context=None):
    """metrics.json `jump` (app/jump_metrics.py); returns a function saving the Figure 6.4 plot, or None."""
    if "body_plan" not in logs:
        return None
    t, robot = logs["t"], p.robot
    nq = 7 + len(robot.joint_names)
    q, v = logs["state"][:, :nq], logs["state"][:, nq:]
    behavior = logs["body_plan"][:, -2]
    windows = jm.jump_windows(t, behavior)
    boxes = jm.obstacle_boxes(p.scenario.terrain.obstacles)
    radius = robot.tire[0]
    wheels = jm.wheel_centres(sim.plant, q, robot.legs) if (windows or boxes) else None
    # Exact: SceneGraph's signed distances robot <-> obstacles; the wheel-sphere bound without a context.
    clearance = (jm.geometry_clearance(sim, context, q) if context is not None and boxes
                 else jm.min_clearance(wheels, radius, boxes) if wheels is not None else None)
    user = UserCommand(logs["user_command"].T)
    metrics["jump"] = jm.jump_metrics(t, q, v, behavior, user.jump_height, ModifiedCommand(
        logs["modified_command"].T).v_drive_x, clearance)
    if metrics["jump"] is None and clearance is not None:
        metrics["jump"] = {"count": 0, "max_base_height_m": float(np.max(q[:, 6])), "min_clearance_m": clearance,
                           "speed_retained": None}
    if not windows:
        return None
    return lambda path: jm.save_jump_plot(path, t, q, wheels, radius, boxes, windows[0])


def recovered_after(sc: Scenario, settle_s: float = 2.0) -> float | None:
    """Time from which the base must be back on its track: settle_s after the last disturbance (issue #11)."""
    ends = [d.start + d.duration for d in sc.disturbances]
    return max(ends) + settle_s if ends else None


def pose_tracking(logs: dict[str, np.ndarray], q: np.ndarray, cmd: ModifiedCommand, settled: float,
                  horizon: int) -> dict | None:
    """metrics.json `pose_tracking`: the body against the state command of the locomotion
    controller (null without it); the hold behaviour keeps no commanded orientation."""
    if "body_plan" not in logs:
        return None
    x_cmd = logs["body_plan"][:, BodyPlan.x_cmd_slice(horizon)]
    rates = np.stack([cmd.roll_rate, cmd.pitch_rate, cmd.yaw_off_rate, cmd.height_rate], axis=1)
    mode = logs["controller_mode"][:, 0]
    out = m.pose_errors(logs["t"], q, x_cmd, np.where((mode == 1)[:, None], rates, np.nan), settled)
    return out


def locomotion_timing(parts, root_context) -> dict:
    """timing.mpc_ms_* / wbic_ms_* of the run: each LeafSystem's own update time, all in."""
    if parts is None or parts.locomotion is None:
        return {}
    out = {}
    for key, system in (("mpc", parts.locomotion.mpc), ("wbic", parts.locomotion.wbic)):
        p50, p99 = system.timing_ms(system.GetMyContextFromRoot(root_context))
        out[f"{key}_ms_p50"], out[f"{key}_ms_p99"] = p50, p99
    return out


def faults_entries(table, logs: dict[str, np.ndarray]) -> list[dict]:
    """metrics.json `faults`: what the arbiter latched, from its last logged `faults` sample."""
    if table is None or "faults" not in logs or len(logs["faults"]) == 0:
        return []
    return table.decode(logs["faults"][-1])


def run_scenario(scenario: str | Path, out_dir: str | Path | None = None, overrides=(), *,
                 progress: bool = True, meshcat: Meshcat | None = None, replay: bool = True,
                 plots: bool = True) -> RunResult:
    """Simulates a scenario and writes DESIGN.md's outputs into out_dir, atomically (outputs.py).

    Bad input, including an `--out` that cannot be written, is a ConfigError raised before the
    simulation; an unexpected error is a RunFailedError whose traceback is out_dir/error.log."""
    p = prepare(scenario, overrides)
    out = Path(out_dir) if out_dir else Path("out") / p.scenario.name
    with staged_output(out) as stage:
        metrics, failures = _simulate_into(stage, p, list(overrides), progress, meshcat, replay, plots)
    return RunResult(out, metrics, failures)


def _simulate_into(stage: Path, p: Prepared, overrides: list[str], progress: bool, meshcat: Meshcat | None,
                   replay: bool, plots: bool) -> tuple[dict, list[str]]:
    if meshcat is None and replay:
        meshcat = Meshcat()
    sim = build_simulation(p.scenario, p.robot, p.config, meshcat=meshcat)
    simulator = make_simulator(sim, p.robot)
    if sim.visualizer is not None:
        sim.visualizer.StartRecording(set_transforms_while_recording=False)
    wall = advance(simulator, p.scenario.duration, progress, p.scenario.name)
    return write_outputs(stage, p, sim, simulator.get_context(), wall, overrides, plots)


def write_outputs(stage: Path, p: Prepared, sim: Simulation, context, wall: float,
                  overrides: list[str], plots: bool = True) -> tuple[dict, list[str]]:
    """metrics.json, log.npz, plots.png and (when the visualizer recorded) replay.html of a finished run."""
    logs = collect_logs(sim, context)
    metrics = compute_metrics(p, logs, wall, sim.controller.arbiter.fault_table)
    metrics["timing"].update(estimator_timing(sim.controller.estimators, context))
    metrics["timing"].update(locomotion_timing(sim.controller, context))
    est, shadow = (metrics.get(k) or {} for k in ("estimator", "estimator_shadow"))
    if est.get("position_rmse_m") is not None and shadow.get("position_rmse_m"):
        metrics["estimator_rmse_ratio"] = est["position_rmse_m"] / shadow["position_rmse_m"]
    jump_plot = add_jump_metrics(metrics, p, sim, logs, context)
    metrics.update(seed=p.scenario.seed, overrides=overrides, version=package_version())
    failures = m.check_expect(p.scenario.expect, metrics)
    metrics["expect_failures"] = failures
    write_json(stage / "metrics.json", metrics)
    np.savez_compressed(stage / "log.npz", **logs)
    if plots:
        save_plots(logs, metrics, p, stage / "plots.png",
                   extra=estimator_panels() + LOCOMOTION_PANELS + ASSISTANT_PANELS)
    if plots and jump_plot is not None:
        jump_plot(stage / "jump.png")
    if sim.visualizer is not None:
        sim.visualizer.StopRecording()
        sim.visualizer.PublishRecording()
        base = sim.plant.GetBodyByName(p.robot.params.base_link)
        path = f"/drake/visualizer/{sim.plant.GetModelInstanceName(base.model_instance())}/{base.name()}"
        (stage / "replay.html").write_text(replay_html(sim.meshcat, path, logs["state"][:, 4:7]))
    return metrics, failures
