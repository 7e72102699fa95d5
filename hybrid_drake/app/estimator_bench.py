"""Benchmark of the estimator's update (`hybrid-drake bench` calls `bench_estimator`).

Times `KalmanEstimator.step` (validation, Eq. 4.4-4.27, everything of one tick but the Drake
port reads) on the sensor samples a simulated drive_straight run logged (every robot sensor
port is logged at the estimator's rate), for both variants: with all legs in contact (the
steady-state gain applies) and under a trot schedule (xi changes every tick, so the full
covariance update runs every tick).
"""

from __future__ import annotations

import time

import numpy as np

from hybrid_drake.config.estimator_config import EstimatorConfig
from hybrid_drake.estimation.kalman import KalmanEstimator, SensorSample
from hybrid_drake.model.robot_interface import ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel

TARGET_P50_MS = 0.08  # issue 10: under 0.08 ms a tick in every contact pattern


def trot_schedule(t: float, period: float = 0.4) -> np.ndarray:
    """s_phi and sub-phase for a trot (FR+HL, FL+HR alternating, stance half a cycle)."""
    out = np.zeros(8)
    for leg, offset in enumerate((0.0, 0.5, 0.5, 0.0)):
        phase = ((t / period) - offset) % 1.0
        out[leg] = 1.0 if phase < 0.5 else 0.0
        out[4 + leg] = (phase % 0.5) / 0.5
    return out


def samples_from_logs(logs: dict[str, np.ndarray], t_from: float = 0.0) -> tuple[np.ndarray, list[SensorSample]]:
    """(times, SensorSample per logged tick from t_from on) from `run.collect_logs` output."""
    keep = np.flatnonzero(logs["t"] >= t_from)
    samples = [SensorSample(**{name: logs[name][k].copy() for name in ROBOT_OUTPUTS}) for k in keep]
    return logs["t"][keep], samples


def _time_steps(kf: KalmanEstimator, samples: list[SensorSample], warmup: int) -> np.ndarray:
    state = kf.initial_state()
    times = []
    for k, s in enumerate(samples):
        start = time.perf_counter()
        state = kf.step(state, s)
        if k >= warmup:
            times.append(time.perf_counter() - start)
    return np.array(times) * 1e3


def bench_estimator(logs: dict[str, np.ndarray], robot: RobotModel, rate_hz: float = 500.0,
                    t_from: float = 0.0) -> dict:
    """p50 / p99 update time in ms per variant and schedule (target p50 <= 0.1 ms)."""
    t, contact = samples_from_logs(logs, t_from)
    trot = [SensorSample(**{**vars(s), "contact_schedule": trot_schedule(tk)})
            for s, tk in zip(contact, t, strict=True)]
    limit = float(np.min(robot.velocity_limits[3::4]))
    out: dict = {}
    for variant in ("wheel_aware", "baseline"):
        kf = KalmanEstimator(robot.leg_geometry, EstimatorConfig(variant=variant), limit,
                             robot.params.hall_pulses_per_rev, rate_hz)
        for label, samples in (("all_contact", contact), ("trot", trot)):
            ms = _time_steps(kf, samples, warmup=len(samples) // 10)
            out[f"{variant}_{label}"] = {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
                                         "ticks": int(len(ms))}
    out["target_p50_ms"] = TARGET_P50_MS
    return out
