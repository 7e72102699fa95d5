"""Benchmark of the MPC tick (issue #9 targets for N = 10: p50 <= 1.0 ms, p99 <= 3 ms on one core).

One tick = `MpcSolver.solve`: whole-body model (5.4.1) + discretisation (5.4.2/5.4.3) ("model"),
condensing and the QP cost ("condense"), the OSQP solve through Drake ("solve"). Run under a trot
whose cycle (0.4 s) spans the horizon, at 80 Hz, so the S_ref pattern shifts as it would; the first
cycle's ticks (which build the per-pattern programs) are left out.

`python -m hybrid_drake.control.mpc_bench` pins BLAS to one thread before numpy is imported (a
threaded small product stalls for milliseconds on a loaded machine); `bench_mpc` called from a
process that imported numpy already relies on that process having done the same.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from hybrid_drake.config.locomotion_config import MpcConfig  # noqa: E402
from hybrid_drake.control import mpc_kernels as mk  # noqa: E402
from hybrid_drake.control.mpc import MpcSolver, initial_state  # noqa: E402
from hybrid_drake.model.robot_model import RobotModel  # noqa: E402

GAIT_PERIOD_S = 0.4  # trot cycle (planning/gaits.py)
RATE_HZ = 80.0


def _trot_inputs(robot: RobotModel, n: int, t: float, speed: float = 0.5, height: float = 0.3):
    """(x0, X_ref, P_ref, S_ref, dt) of a trot at `speed` at time t: FR+HL then FL+HR, half a cycle each."""
    dt = GAIT_PERIOD_S / n
    tk = t + dt * np.arange(1, n + 1)
    phase = (tk / GAIT_PERIOD_S) % 1.0
    first = phase < 0.5
    s_ref = np.stack([first, ~first, ~first, first], axis=1).astype(float)
    x_ref = np.zeros((n, 12))
    x_ref[:, mk.POS], x_ref[:, mk.POS + 2], x_ref[:, mk.VEL] = speed * tk, height, speed
    feet = robot.default_stance(height) + robot.leg_geometry.hip_offsets
    p_ref = np.repeat(feet[None], n, axis=0)
    p_ref[:, :, 0] -= speed * (phase[:, None] % 0.5 - 0.25) * GAIT_PERIOD_S
    wobble = 0.01 * np.sin(2 * np.pi * t / GAIT_PERIOD_S)
    x0 = initial_state(np.array([wobble, -wobble, 0.0]), np.array([speed * t, 0.0, height + wobble]),
                       np.zeros(3), np.array([speed, 0.0, 0.0]), 0.0)
    return x0, x_ref, p_ref, s_ref, dt


def bench_mpc(horizons=(5, 10, 20, 40), duration_s: float = 5.0, robot: RobotModel | None = None) -> dict:
    """p50 / p99 of the MPC tick and its parts in ms per horizon N (no solve may fail)."""
    robot = robot or RobotModel.load("wheeled_mini_cheetah")
    out: dict = {}
    for n in horizons:
        solver = MpcSolver(robot, MpcConfig(horizon_steps=n))
        ticks = int(duration_s * RATE_HZ)
        warmup = int(GAIT_PERIOD_S * RATE_HZ) + 1
        total, parts, failed = [], {"model_ms": [], "condense_ms": [], "solve_ms": []}, 0
        for i in range(ticks):
            inputs = _trot_inputs(robot, n, i / RATE_HZ)
            start = time.perf_counter()
            sol = solver.solve(*inputs)
            elapsed = (time.perf_counter() - start) * 1e3
            failed += not sol.ok
            if i >= warmup:
                total.append(elapsed)
                for key in parts:
                    parts[key].append(sol.times_ms.get(key, 0.0))
        row = {"tick_p50_ms": float(np.percentile(total, 50)), "tick_p99_ms": float(np.percentile(total, 99)),
               "ticks": len(total), "failed": failed, "patterns": len(solver._programs)}
        for key, values in parts.items():
            row[key.replace("_ms", "_p50_ms")] = float(np.percentile(values, 50))
        out[f"N{n}"] = row
    out["target_N10"] = {"p50_ms": 1.0, "p99_ms": 3.0}
    return out


def main() -> None:
    print(json.dumps(bench_mpc(), indent=1))


if __name__ == "__main__":
    main()
