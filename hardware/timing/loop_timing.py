"""The loop's timing figures from RobotHardware's Context (period, deadlines, tick CPU and span)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context

from hybrid_drake.hardware.robot.hardware_status import HIST_BIN, HIST_BINS
from hybrid_drake.hardware.robot.robot_hardware import RobotHardware


def loop_timing(hw: RobotHardware, context: Context) -> dict[str, float]:
    """Loop period statistics from the Context: p50/p99/mean/max (ms) and jitter (std, ms);
    deadline misses, the slots the loop dropped (and per minute of loop time); overruns, ticks whose
    computation outlasted their period (counted at the chain end); with a chain-end event, the period's
    computation: tick_span_* (loop clock, from the tick to the last stage) and tick_cpu_*."""
    c = hw.counters(context)
    hist = hw.period_histogram(context)
    n = c["period_n"]
    if n < 1:
        return {"n": 0}
    cdf = np.cumsum(hist) / hist.sum()
    mids = (np.arange(HIST_BINS) + 0.5) * HIST_BIN
    mean = c["period_sum"] / n
    std = max(c["period_sumsq"] / n - mean * mean, 0.0) ** 0.5
    ticks = {}
    if c["tick_n"] > 0:
        for name, h, top in zip(("tick_span", "tick_cpu"), hw.tick_histograms(context),
                                (c["tick_span_max"], c["tick_cpu_max"]), strict=True):
            p50, p99 = _percentiles(h, (0.5, 0.99))
            ticks.update({f"{name}_p50_ms": p50, f"{name}_p99_ms": p99, f"{name}_max_ms": 1e3 * top})
    seconds = n / hw.cfg.loop_rate_hz
    return {
        **ticks,
        "misses_per_min": 60.0 * c["deadline_misses"] / max(seconds, 1e-9),
        "n": int(n),
        "nominal_ms": 1e3 / hw.cfg.loop_rate_hz,
        "p50_ms": 1e3 * float(mids[np.searchsorted(cdf, 0.5)]),
        "p99_ms": 1e3 * float(mids[np.searchsorted(cdf, 0.99)]),
        "mean_ms": 1e3 * mean,
        "max_ms": 1e3 * c["period_max"],
        "jitter_std_ms": 1e3 * std,
        "deadline_misses": int(c["deadline_misses"]),
        "overruns": int(c["overruns"]),
    }


def _percentiles(hist: np.ndarray, qs: tuple[float, ...]) -> list[float]:
    """Percentiles (ms) of a HIST_BIN histogram, bin centres."""
    cdf = np.cumsum(hist) / max(hist.sum(), 1.0)
    return [1e3 * (float(np.searchsorted(cdf, q)) + 0.5) * HIST_BIN for q in qs]
