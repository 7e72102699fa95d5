"""`hybrid-drake bench`: realtime factor of drive_straight and per-block tick times.

Targets live here and in metrics.json `timing`, not in timed tests: a noisy machine must not
fail the suite. Each benchmark prints its figure and the target beside it.
"""

from __future__ import annotations

import importlib
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hybrid_drake.app.run import advance, make_simulator, prepare
from hybrid_drake.planning.command_source import command_at
from hybrid_drake.planning.input_modifier import MODIFIED_COMMAND_SIZE, modify

RTF_TARGET = 5.0  # issue 2: point-contact plant with the hold behaviour, one core


def time_calls(fn: Callable[[], object], n: int) -> dict[str, float]:
    """p50 / p99 of n calls, in ms."""
    fn()  # warm-up
    samples = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - t0
    return {"p50_ms": float(np.percentile(samples, 50) * 1e3), "p99_ms": float(np.percentile(samples, 99) * 1e3)}


def bench_realtime(scenario: str = "drive_straight", duration: float | None = None) -> dict[str, float]:
    """Realtime factor of a scenario without Meshcat: the plant, sensors and controller."""
    from hybrid_drake.diagrams.simulation import build_simulation

    p = prepare(scenario, [f"duration={duration}"] if duration else [])
    sim = build_simulation(p.scenario, p.robot, p.config)
    simulator = make_simulator(sim, p.robot)
    wall = advance(simulator, p.scenario.duration, progress=False, label=scenario)
    return {"scenario": scenario, "sim_s": p.scenario.duration, "wall_s": wall,
            "realtime_factor": p.scenario.duration / wall}


def bench_blocks(n: int) -> dict[str, dict[str, float]]:
    """Tick times of the blocks' math, called the way their LeafSystems call it."""
    from hybrid_drake.control.stand_hold import StandHold

    p = prepare("drive_straight")
    cmd = command_at(p.scenario.commands, 3.0)
    state = np.zeros(MODIFIED_COMMAND_SIZE)
    hold = StandHold(p.robot, p.config.hold, p.config.rates.wbic_hz)
    ramp = np.concatenate([[1.0, 0.0], np.tile(p.robot.params.rest_pose, 4)])
    modified = modify(p.config.input_modifier, state, cmd, 1 / 80)
    return {
        "input_modifier": time_calls(lambda: modify(p.config.input_modifier, state, cmd, 1 / 80), n),
        "stand_hold": time_calls(lambda: hold.targets(3.0, ramp, modified), n),
    }


# Benchmarks contributed by other parts: module -> function returning a dict of figures.
OPTIONAL = {
    "estimator": ("hybrid_drake.app.estimator_bench", "bench_estimator"),
    "hardware_loop": ("hybrid_drake.app.hardware_bench", "run_loop_benchmark"),
}


def run_benchmarks(quick: bool = False, out: str | Path = "out/bench.json") -> int:
    results: dict[str, object] = {}
    rt = bench_realtime(duration=2.0 if quick else None)
    results["realtime"] = rt
    print(f"realtime factor (drive_straight, no Meshcat): {rt['realtime_factor']:.2f}x  (target >= {RTF_TARGET}x)")
    blocks = bench_blocks(500 if quick else 3000)
    results["blocks"] = blocks
    for name, fig in blocks.items():
        print(f"{name:>16}: p50 {fig['p50_ms']:.3f} ms, p99 {fig['p99_ms']:.3f} ms per tick")
    for name, (module, fn) in OPTIONAL.items():
        try:
            bench = getattr(importlib.import_module(module), fn)
        except (ImportError, AttributeError):
            continue
        fig = bench(1.0) if name == "hardware_loop" and quick else bench()
        results[name] = fig
        print(f"{name:>16}: {json.dumps(fig)}")
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written to {path}")
    return 0
