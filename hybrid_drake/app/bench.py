"""`hybrid-drake bench`: realtime factors of drive_straight, the CPU budget per block and
per-block tick times.

Targets live here and in metrics.json `timing`, not in timed tests: a noisy machine must not
fail the suite. Each benchmark prints its figure (and its target where there is one) and
all of them go to out/bench.json; one line with the commit is appended to bench/history.jsonl.
Realtime factors are given in wall time and in process CPU time (the one a busy neighbour on a
shared machine moves least). The budget (app/budget.py) is ms of CPU per simulated second of
every block in drive_straight and gait_trot (issue 10: the full loop's target is <= 500 ms).
BLAS is pinned to one thread by the CLI before numpy loads (the controller runs on one core; a
threaded BLAS would measure the machine, not the code).
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.app.budget import BlockTimer, print_budget, run_budget, split_cpp
from hybrid_drake.app.estimator_bench import bench_estimator
from hybrid_drake.app.plant_replay import plant_in_loop
from hybrid_drake.app.run import Prepared, advance, collect_logs, make_simulator, prepare
from hybrid_drake.control.stand_hold import StandHold
from hybrid_drake.diagrams.simulation import build_simulation
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.planning.command_source import command_at
from hybrid_drake.planning.input_modifier import modify, pack_modifier_config
from hybrid_drake.sim.plant import add_plant, add_sensors, initial_state, set_friction, set_joint_gains

RTF_TARGET = 5.0  # issue 2: point-contact plant with the hold behaviour, one core
SCENARIO = "drive_straight"
QUICK_S = 2.0  # simulated seconds per realtime run with --quick: stand-up and the start of the drive
# The issue-10 full loop is trot_while_driving (trot while driving 1 m/s, one estimator): its total
# is held against BUDGET_TARGET_MS.
BUDGET_SCENARIOS = ("drive_straight", "gait_trot", "trot_while_driving")
FULL_LOOP = "trot_while_driving"
BUDGET_TARGET_MS = 500.0  # issue 10: CPU ms per simulated s of the full loop (2x real time on one core)
BUDGET_QUICK_S = 3.0  # with --quick: the stand-up and 1.5 s of driving (trotting)
BUDGET_EXTRAS = ("sim_s", "loggers", "plant_replay")  # a budget entry's keys that are not table rows


def time_calls(fn: Callable[[], object], n: int) -> dict[str, float]:
    """p50 / p99 of n calls, in ms."""
    fn()  # warm-up
    samples = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - t0
    return {"p50_ms": float(np.percentile(samples, 50) * 1e3), "p99_ms": float(np.percentile(samples, 99) * 1e3)}


def _figure(duration: float, wall: float, cpu: float | None = None) -> dict[str, float]:
    """Wall-clock realtime factor and, when given, process CPU per simulated second (what a busy
    neighbour on a shared machine moves least) with the realtime factor it implies on one core."""
    out = {"sim_s": duration, "wall_s": wall, "realtime_factor": duration / wall}
    if cpu is not None:
        out.update(cpu_ms_per_sim_s=cpu / duration * 1e3, cpu_realtime_factor=duration / cpu)
    return out


def bench_drive(p: Prepared, *, estimators: bool, replay: bool) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Realtime factor of the scenario (plant, sensors, controller; optionally the estimators
    and a Meshcat replay recording, as `hybrid-drake run` records it) and the run's logs."""
    meshcat = Meshcat() if replay else None
    sim = build_simulation(p.scenario, p.robot, p.config, meshcat=meshcat, estimators=estimators)
    simulator = make_simulator(sim, p.robot)
    if sim.visualizer is not None:
        sim.visualizer.StartRecording(set_transforms_while_recording=False)
    cpu = time.process_time()
    wall = advance(simulator, p.scenario.duration, progress=False, label=p.scenario.name)
    cpu = time.process_time() - cpu
    return _figure(p.scenario.duration, wall, cpu), collect_logs(sim, simulator.get_context())


def bench_plant_only(p: Prepared) -> dict[str, float]:
    """Realtime factor of the plant and its sensors alone: constant joint commands (the
    resting pose, wheels still), no controller, no logging. `cpp_ms_per_sim_s`: its CPU time
    less the Python sensors', per simulated second (the plant step and Drake's IMU sensors)."""
    timer = BlockTimer()
    with timer.instrument():
        diagram, plant = _plant_only_diagram(p)
    simulator = Simulator(diagram)
    initial_state(plant, plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), p.robot)
    simulator.Initialize()
    for key in timer.seconds:
        timer.seconds[key] = 0.0
    cpu = time.process_time()
    wall = advance(simulator, p.scenario.duration, progress=False, label="plant")
    cpu = time.process_time() - cpu
    fig = _figure(p.scenario.duration, wall, cpu)
    fig["cpp_ms_per_sim_s"] = (cpu - sum(timer.seconds.values())) / p.scenario.duration * 1e3
    return fig


def _plant_only_diagram(p: Prepared):
    builder = DiagramBuilder()
    plant, scene_graph, instance = add_plant(builder, p.scenario.plant, p.robot)
    set_joint_gains(plant, p.robot, p.config)
    plant.Finalize()
    set_friction(plant, scene_graph, p.scenario.plant.friction)
    add_sensors(builder, plant, p.robot, 1.0 / p.config.rates.estimator_hz, p.scenario.seed, p.scenario.sensors)
    rest = np.concatenate([np.tile(np.append(p.robot.params.rest_pose, 0.0), 4), np.zeros(N_JOINTS)])
    desired = builder.AddSystem(ConstantVectorSource(rest))
    torque = builder.AddSystem(ConstantVectorSource(np.zeros(N_JOINTS)))
    builder.Connect(desired.get_output_port(), plant.get_desired_state_input_port(instance))
    builder.Connect(torque.get_output_port(), plant.get_actuation_input_port(instance))
    return builder.Build(), plant


def bench_blocks(p: Prepared, n: int) -> dict[str, dict[str, float]]:
    """Tick times of the controller blocks' math, called the way their LeafSystems call it."""
    cmd = command_at(p.scenario.commands, 3.0)
    state = np.zeros(MODIFIED_COMMAND_SIZE)
    hold = StandHold(p.robot, p.config.hold, p.config.rates.wbic_hz, p.config.wheel)
    dt = 1.0 / p.config.rates.planner_hz
    mc = pack_modifier_config(p.config.input_modifier)
    modified = modify(mc, state, cmd, dt)
    ramp = hold.start_ramp(0.0, np.tile(p.robot.params.rest_pose, 4), modified)
    return {
        "input_modifier": time_calls(lambda: modify(mc, state, cmd, dt), n),
        "stand_hold": time_calls(lambda: hold.targets(3.0, ramp, modified), n),
    }


def bench_budget(quick: bool) -> dict[str, dict]:
    """CPU per simulated second of every block (app/budget.py) in BUDGET_SCENARIOS, run long enough
    to include locomotion after the stand-up; the plant's C++ cost from a replay of the same run's
    plant commands (app/plant_replay.py: the plant in that run's contacts, `plant_replay.exact` says
    the replay retraced the run bit for bit), the loggers' measured alone."""
    out = {}
    for name in BUDGET_SCENARIOS:
        p = prepare(name)
        sim_s = BUDGET_QUICK_S if quick else p.scenario.duration
        table, loggers = run_budget(p.scenario, p.robot, p.config, sim_s)
        plant = plant_in_loop(p, sim_s)
        out[name] = split_cpp(table, plant["cpp_ms_per_sim_s"], loggers["ms_per_sim_s"])
        out[name].update(sim_s=sim_s, loggers=loggers, plant_replay=plant)
        print_budget(f"{name}, {sim_s:g} s", {k: v for k, v in out[name].items() if k not in BUDGET_EXTRAS})
        print(f"  (plant replayed from the run's own commands: {'exact' if plant['exact'] else 'NOT exact'}, "
              f"max state difference {plant['max_state_error']:.3g})")
    full = out[FULL_LOOP]["total"]["ms_per_sim_s"]
    print(f"full loop ({FULL_LOOP}), timed per block: {full:.0f} ms of CPU per simulated s (the timing's own "
          "cost included; the untimed figure is the realtime one)")
    return out


def _print_rtf(label: str, fig: dict[str, float], target: float | None = None) -> None:
    aim = f"  (target >= {target}x)" if target else ""
    cpu = f"; CPU {fig['cpu_ms_per_sim_s']:5.0f} ms per sim s = {fig['cpu_realtime_factor']:.2f}x" \
        if "cpu_ms_per_sim_s" in fig else ""
    print(f"realtime factor, {label:<52}: {fig['realtime_factor']:6.2f}x{cpu}{aim}")


def append_history(results: dict, path: str | Path) -> None:
    """One JSON line per bench run with the commit (and whether the tree had changes), so that a
    regression shows against the runs before it."""
    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", *args], capture_output=True, text=True, timeout=10,
                                  check=True).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    line = {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "commit": git("rev-parse", "HEAD"),
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no")), "quick": results["quick"],
            "load_avg_1min": os.getloadavg()[0], "realtime": results["realtime"],
            "budget": {name: {row: v["ms_per_sim_s"] for row, v in table.items() if isinstance(v, dict)
                              and "ms_per_sim_s" in v and row != "loggers"}
                       for name, table in results["budget"].items()}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as f:
        f.write(json.dumps(line) + "\n")


def run_benchmarks(quick: bool = False, out: str | Path = "out/bench.json",
                   history: str | Path | None = "bench/history.jsonl") -> int:
    """Runs every benchmark, prints the figures and writes them to `out` (JSON)."""
    p = prepare(SCENARIO, [f"duration={QUICK_S}"] if quick else [])
    results: dict[str, object] = {"scenario": SCENARIO, "quick": quick,
                                  "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}
    rt: dict[str, dict[str, float]] = {}
    rt["estimators_and_replay"], _ = bench_drive(p, estimators=True, replay=True)
    _print_rtf(f"{SCENARIO}, full controller + replay", rt["estimators_and_replay"])
    rt["estimators"], logs = bench_drive(p, estimators=True, replay=False)
    _print_rtf(f"{SCENARIO}, full controller (estimators, MPC, WBIC)", rt["estimators"])
    rt["no_estimators"], _ = bench_drive(p, estimators=False, replay=False)
    _print_rtf(f"{SCENARIO}, stand/hold only (no estimators)", rt["no_estimators"], RTF_TARGET)
    rt["plant_only"] = bench_plant_only(p)
    _print_rtf("plant + sensors only", rt["plant_only"])
    # Issue 10's figure: the full loop as `run` runs it, without the budget's per-block timing.
    full = prepare(FULL_LOOP, [f"duration={BUDGET_QUICK_S}"] if quick else [])
    rt["full_loop"], _ = bench_drive(full, estimators=True, replay=False)
    _print_rtf(f"{FULL_LOOP}, the full loop (issue 10)", rt["full_loop"])
    print(f"full loop ({FULL_LOOP}), untimed: {rt['full_loop']['cpu_ms_per_sim_s']:.0f} ms of CPU per simulated s "
          f"(target <= {BUDGET_TARGET_MS:.0f})")
    results["realtime"] = rt
    results["budget"] = bench_budget(quick)

    blocks = bench_blocks(p, 500 if quick else 3000)
    # The estimator on the run's own sensor samples, from the end of the stand-up on.
    est = bench_estimator(logs, p.robot, p.config.rates.estimator_hz, t_from=p.config.hold.stand_up_duration)
    for key in ("wheel_aware_all_contact", "wheel_aware_trot", "baseline_all_contact", "baseline_trot"):
        blocks[f"estimator_{key}"] = est[key]
    results["blocks"] = blocks
    results["estimator_target_p50_ms"] = est["target_p50_ms"]
    for name, fig in blocks.items():
        print(f"{name:>32}: p50 {fig['p50_ms']:.3f} ms, p99 {fig['p99_ms']:.3f} ms per tick")
    from hybrid_drake.control.mpc_bench import bench_mpc
    from hybrid_drake.control.wbic_bench import bench_wbic

    # The MPC tick (whole-body model + discretisation + condensing + solve) for N = 5..40, trot.
    results["mpc"] = bench_mpc(horizons=(5, 10) if quick else (5, 10, 20, 40), duration_s=1.0 if quick else 5.0,
                               robot=p.robot)
    for key, row in results["mpc"].items():
        if key.startswith("N"):
            print(f"{'mpc ' + key:>32}: p50 {row['tick_p50_ms']:.3f} ms, p99 {row['tick_p99_ms']:.3f} ms per tick "
                  f"(model {row['model_p50_ms']:.2f}, condense {row['condense_p50_ms']:.2f}, "
                  f"solve {row['solve_p50_ms']:.2f})  (target N10: p50 <= 1.0, p99 <= 3.0)")
    results["wbic"] = bench_wbic(300 if quick else 2000)
    for key, row in results["wbic"].items():
        print(f"{'wbic ' + key:>32}: p50 {row['p50_ms']:.3f} ms, p99 {row['p99_ms']:.3f} ms per tick "
              "(target p50 <= 0.4, p99 <= 1.0)")
    from hybrid_drake.app.hardware_bench import run_loop_benchmark

    results["hardware_loop"] = run_loop_benchmark(1.0) if quick else run_loop_benchmark()
    print(f"{'hardware_loop':>32}: {json.dumps(results['hardware_loop'])}")
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2) + "\n")
    if history is not None:
        append_history(results, history)
        print(f"history line appended to {history}")
    print(f"written to {path}")
    return 0
