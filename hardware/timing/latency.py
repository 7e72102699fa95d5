"""The machine's floor for the loop: an empty loop on the loop's schedule (cyclictest's idea).

`empty_loop_latency` sleeps to each slot of a `rate_hz` schedule exactly as the hardware loop's
monitor does (`session.sleep_until`), measures how late each wake-up is, and counts deadline misses
and dropped slots with the watchdog's own rule (`safety.deadline_step`, `safety.skipped_periods`).
A tick that does nothing cannot be late for its own work: whatever it misses is the machine's
(timer and wake-up latency, a virtual CPU the host did not run, RT throttling, interrupts), so
the hardware loop's misses on the same machine and scheduling are the controller's only beyond
this figure (an empty loop sleeps longer, so it meets more of the machine's wake-up latency: the
figure is the machine's, not a bound below the loop's).
`hybrid-drake hardware CONFIG --latency-check S` runs it at the config's rate, slack and `realtime:`;
with `--with-load` the loop spins for a tick's CPU time in each slot and the virtual robot's and the
MPC worker's load run beside it (latency_load.py): the floor under the load of a `--bus virtual` run.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.hardware.loading import load_hardware_config
from hybrid_drake.hardware.robot.safety import deadline_step, skipped_periods
from hybrid_drake.hardware.robot.session import sleep_until
from hybrid_drake.hardware.timing.latency_load import LOOP_WORK_S, Load, format_neighbours, neighbours, spin_until
from hybrid_drake.hardware.timing.realtime import mpc_worker_priority, realtime


def empty_loop_latency(rate_hz: float, seconds: float, slack: float, max_missed: int, work_s: float = 0.0) -> dict:
    """{wake_p50_ms, wake_p99_ms, wake_p999_ms, wake_max_ms, ticks, deadline_misses, misses_per_min,
    longest_streak, would_trip, cpu_core}: lateness of each wake-up after its slot (ms), slots missed
    by the watchdog's rule, the longest run of slots missed in a row, how many times a streak reached
    `max_missed` (the loop would have gone to damping), and the thread's CPU use (cores). With
    `work_s` > 0 each tick spins that long after its wake-up (a tick's CPU time, no allocation)."""
    period = 1.0 / rate_hz
    n = max(1, int(seconds * rate_hz))
    late = np.empty(n)  # allocated before the loop: nothing in it allocates an array
    misses = streak = longest = trips = 0
    cpu0 = time.thread_time()
    anchor = time.perf_counter() + period
    for k in range(n):
        slot = anchor + k * period
        sleep_until(slot)
        lateness = time.perf_counter() - slot
        late[k] = lateness
        if work_s > 0.0:
            spin_until(slot + lateness + work_s)
        before = streak
        missed, streak = deadline_step(lateness, period, slack, streak)
        if missed:
            misses += missed
            anchor += skipped_periods(lateness, period) * period
            longest = max(longest, streak)
            trips += before < max_missed <= streak  # once a streak: the loop would have stopped there
        else:
            streak = 0  # on time (its work ends within the period: work_s < the period, checked by the caller)
    cpu = time.thread_time() - cpu0
    ms = late * 1e3
    return {"wake_p50_ms": float(np.percentile(ms, 50)), "wake_p99_ms": float(np.percentile(ms, 99)),
            "wake_p999_ms": float(np.percentile(ms, 99.9)), "wake_max_ms": float(ms.max()), "ticks": n,
            "deadline_misses": misses, "misses_per_min": 60.0 * misses / (n * period),
            "longest_streak": longest, "would_trip": trips, "cpu_core": cpu / (n * period)}


def format_latency(r: dict, got: dict, work_s: float = 0.0, load: list[str] | None = None) -> str:
    what = f"loop spinning {work_s * 1e3:.2f} ms a tick" if work_s > 0.0 else "empty loop"
    return "\n".join([
        f"{what}: {r['ticks']} ticks, {got.get('scheduler', '?')}, CPUs {got.get('cpus', 'all')}",
        f"wake-up after its slot: p50 {r['wake_p50_ms']:.3f} ms, p99 {r['wake_p99_ms']:.3f} ms, "
        f"p99.9 {r['wake_p999_ms']:.3f} ms, max {r['wake_max_ms']:.3f} ms",
        f"deadline misses: {r['deadline_misses']} ({r['misses_per_min']:.1f} per minute), longest streak "
        f"{r['longest_streak']}, the watchdog would have tripped {r['would_trip']} times",
        *(load or []),
        *[f"warning: {w}" for w in got.get("warnings", [])],
        "with nothing of the controller in the loop: these misses are the machine's, not the controller's",
    ])


def run_latency_check(config_path: str, seconds: float, with_load: bool = False) -> int:
    """`hybrid-drake hardware CONFIG --latency-check S [--with-load]`: the loop at the config's
    `loop_rate_hz`, `safety.deadline_slack` and `max_missed_deadlines`, under its `realtime:`
    scheduling; with the load, the neighbours at `virtual.fifo_priority` and the MPC worker's
    priority. Exit 0, or 2 on bad input."""
    try:
        if not (math.isfinite(seconds) and 0.0 < seconds <= 3600.0):
            raise ConfigError(None, "--latency-check", f"{seconds} is not allowed: seconds in (0, 3600]")
        cfg = load_hardware_config(config_path)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    slack, trip = cfg.safety.deadline_slack, cfg.safety.max_missed_deadlines
    if not with_load:
        with realtime(cfg.realtime, apply=True) as got:
            r = empty_loop_latency(cfg.loop_rate_hz, seconds, slack, trip)
        print(format_latency(r, got))
        return 0
    work = min(LOOP_WORK_S, 0.9 / cfg.loop_rate_hz)  # a tick's work within its period
    duties = neighbours(cfg.virtual.plant.time_step, cfg.virtual.fifo_priority,
                        mpc_worker_priority(cfg.realtime.fifo_priority))
    with Load(duties, seconds) as load:
        with realtime(cfg.realtime, apply=True) as got:
            load.go()
            r = empty_loop_latency(cfg.loop_rate_hz, seconds, slack, trip, work_s=work)
        lines = format_neighbours(duties, load.scheduling, load.results())
    print(format_latency(r, got, work, lines))
    return 0
