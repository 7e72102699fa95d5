"""Benchmark of the estimator's update (`hybrid-drake bench` calls `bench_estimator`).

Times `KalmanEstimator.step` (validation, Eq. 4.4-4.27, everything of one tick but the Drake
port reads) on synthetic 2 m/s driving data from pinocchio, for both variants: with all legs
in contact (the steady-state gain applies) and under a trot schedule (xi changes every tick,
so the full covariance update runs every tick).
"""

from __future__ import annotations

import time

import numpy as np
from synthetic_driving import drive_straight

from hybrid_drake.config.estimator_config import EstimatorConfig
from hybrid_drake.estimation.kalman import KalmanEstimator, SensorSample
from hybrid_drake.model.robot_model import RobotModel


def _trot_schedule(t: float, period: float = 0.4) -> np.ndarray:
    """s_phi and sub-phase for a trot (FR+HL, FL+HR alternating, stance half a cycle)."""
    out = np.zeros(8)
    for leg, offset in enumerate((0.0, 0.5, 0.5, 0.0)):
        phase = ((t / period) - offset) % 1.0
        out[leg] = 1.0 if phase < 0.5 else 0.0
        out[4 + leg] = (phase % 0.5) / 0.5
    return out


def _time_steps(kf: KalmanEstimator, samples: list[SensorSample], warmup: int) -> np.ndarray:
    state = kf.initial_state()
    times = []
    for k, s in enumerate(samples):
        start = time.perf_counter()
        state = kf.step(state, s)
        if k >= warmup:
            times.append(time.perf_counter() - start)
    return np.array(times) * 1e3


def bench_estimator(duration_s: float = 2.0, robot: RobotModel | None = None) -> dict:
    """p50 / p99 update time in ms per variant and schedule (target p50 <= 0.1 ms)."""
    robot = robot or RobotModel.load("wheeled_mini_cheetah")
    run = drive_straight(robot, speed=2.0, duration=duration_s, ramp_s=0.5)
    trot = [SensorSample(**{**vars(s), "contact_schedule": _trot_schedule(t)})
            for s, t in zip(run.samples, run.t, strict=True)]
    limit = float(np.min(robot.velocity_limits[3::4]))
    out: dict = {}
    for variant in ("wheel_aware", "baseline"):
        kf = KalmanEstimator(robot.leg_geometry, EstimatorConfig(variant=variant), limit,
                             robot.params.hall_pulses_per_rev)
        for label, samples in (("all_contact", run.samples), ("trot", trot)):
            ms = _time_steps(kf, samples, warmup=len(samples) // 10)
            out[f"{variant}_{label}"] = {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
                                         "ticks": int(len(ms))}
    out["p50_ms"] = out["wheel_aware_all_contact"]["p50_ms"]
    out["p99_ms"] = out["wheel_aware_all_contact"]["p99_ms"]
    out["target_p50_ms"] = 0.1
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(bench_estimator(), indent=2))
