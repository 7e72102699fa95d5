"""Loop timing benchmark: the hardware diagram at its configured rate on the virtual bus.

`run_loop_benchmark(seconds)` runs the bundled configuration against the simulated robot in
real time (paced on the loop clock, which leaves out the simulated robot's own computation;
see session.LoopClock) and reports the loop period's p50/p99, jitter and deadline misses.
"""

from __future__ import annotations

import dataclasses

from hybrid_drake.hardware.config import bundled_config_path, load_hardware_config


def run_loop_benchmark(seconds: float = 3.0, config_path: str | None = None) -> dict:
    """{rate_hz, period_ms_p50, period_ms_p99, period_ms_max, jitter_ms_std, deadline_misses, faults, ...}."""
    from hybrid_drake.diagrams.hardware import run_session

    cfg = load_hardware_config(config_path or bundled_config_path())
    cfg = dataclasses.replace(cfg, realtime_rate=1.0)
    summary = run_session(cfg, True, seconds)
    t = summary.get("timing", {})
    return {
        "rate_hz": cfg.loop_rate_hz,
        "seconds": seconds,
        "ticks": t.get("n", 0) + 1 if t.get("n") else 0,
        "period_ms_p50": t.get("p50_ms"),
        "period_ms_p99": t.get("p99_ms"),
        "period_ms_max": t.get("max_ms"),
        "period_ms_mean": t.get("mean_ms"),
        "jitter_ms_std": t.get("jitter_std_ms"),
        "deadline_misses": t.get("deadline_misses"),
        "faults": [f["cause"] for f in summary["faults"]],
        "frames_sent": summary["frames"]["sent"],
        "wall_time_s": summary["wall_time_s"],
    }


def main() -> None:
    import json

    print(json.dumps(run_loop_benchmark(), indent=2))


if __name__ == "__main__":
    main()
