"""`hybrid-drake bench`: realtime factors of drive_straight and per-block tick times.

Targets live here and in metrics.json `timing`, not in timed tests: a noisy machine must not
fail the suite. Each benchmark prints its figure (and its target where there is one) and
all of them go to out/bench.json. BLAS is pinned to one thread by the CLI before numpy loads
(the controller runs on one core; a threaded BLAS would measure the machine, not the code).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.app.estimator_bench import bench_estimator
from hybrid_drake.app.run import Prepared, advance, collect_logs, make_simulator, prepare
from hybrid_drake.control.stand_hold import StandHold
from hybrid_drake.diagrams.simulation import build_simulation
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.planning.command_source import command_at
from hybrid_drake.planning.input_modifier import MODIFIED_COMMAND_SIZE, modify
from hybrid_drake.sim.plant import add_plant, add_sensors, initial_state, set_friction, set_joint_gains

RTF_TARGET = 5.0  # issue 2: point-contact plant with the hold behaviour, one core
SCENARIO = "drive_straight"
QUICK_S = 2.0  # simulated seconds per realtime run with --quick: stand-up and the start of the drive


def time_calls(fn: Callable[[], object], n: int) -> dict[str, float]:
    """p50 / p99 of n calls, in ms."""
    fn()  # warm-up
    samples = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - t0
    return {"p50_ms": float(np.percentile(samples, 50) * 1e3), "p99_ms": float(np.percentile(samples, 99) * 1e3)}


def _figure(duration: float, wall: float) -> dict[str, float]:
    return {"sim_s": duration, "wall_s": wall, "realtime_factor": duration / wall}


def bench_drive(p: Prepared, *, estimators: bool, replay: bool) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Realtime factor of the scenario (plant, sensors, controller; optionally the estimators
    and a Meshcat replay recording, as `hybrid-drake run` records it) and the run's logs."""
    meshcat = Meshcat() if replay else None
    sim = build_simulation(p.scenario, p.robot, p.config, meshcat=meshcat, estimators=estimators)
    simulator = make_simulator(sim, p.robot)
    if sim.visualizer is not None:
        sim.visualizer.StartRecording(set_transforms_while_recording=False)
    wall = advance(simulator, p.scenario.duration, progress=False, label=p.scenario.name)
    return _figure(p.scenario.duration, wall), collect_logs(sim, simulator.get_context())


def bench_plant_only(p: Prepared) -> dict[str, float]:
    """Realtime factor of the plant and its sensors alone: constant joint commands (the
    resting pose, wheels still), no controller, no logging."""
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
    diagram = builder.Build()
    simulator = Simulator(diagram)
    initial_state(plant, plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), p.robot)
    simulator.Initialize()
    return _figure(p.scenario.duration, advance(simulator, p.scenario.duration, progress=False, label="plant"))


def bench_blocks(p: Prepared, n: int) -> dict[str, dict[str, float]]:
    """Tick times of the controller blocks' math, called the way their LeafSystems call it."""
    cmd = command_at(p.scenario.commands, 3.0)
    state = np.zeros(MODIFIED_COMMAND_SIZE)
    hold = StandHold(p.robot, p.config.hold, p.config.rates.wbic_hz, p.config.wheel)
    dt = 1.0 / p.config.rates.planner_hz
    modified = modify(p.config.input_modifier, state, cmd, dt)
    ramp = hold.start_ramp(0.0, np.tile(p.robot.params.rest_pose, 4), modified)
    return {
        "input_modifier": time_calls(lambda: modify(p.config.input_modifier, state, cmd, dt), n),
        "stand_hold": time_calls(lambda: hold.targets(3.0, ramp, modified), n),
    }


def _print_rtf(label: str, fig: dict[str, float], target: float | None = None) -> None:
    aim = f"  (target >= {target}x)" if target else ""
    print(f"realtime factor, {label:<52}: {fig['realtime_factor']:6.2f}x{aim}")


def run_benchmarks(quick: bool = False, out: str | Path = "out/bench.json") -> int:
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
    results["realtime"] = rt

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
    print(f"written to {path}")
    return 0
