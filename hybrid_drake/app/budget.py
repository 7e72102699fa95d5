"""CPU budget of a closed-loop run, per block: ms of process CPU time per simulated second.

Process CPU time (not wall time), so a busy neighbour on a shared machine moves the figures
little. Python blocks are timed by wrapping every callback a LeafSystem declares (update events,
output-port calcs) while the diagram is built; the time is exclusive (a block's Eval that runs
another Python block's calc is charged to that block). What is left of the run's total is C++:
the plant step with its actuator PD and contact, Drake's sensors, loggers and the framework.
The loggers are measured alone (`logger_cost`), the plant with Drake's sensors in a replay of
the run's own plant commands (app/plant_replay.py, so in the run's contacts); the rest of the C++
share is the framework row. The timing itself
costs two clock reads a callback, about 5 % of the total, and lands in the framework row.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Callable, Iterator

from pydrake.systems.framework import LeafSystem

_DECLARE = ("DeclarePeriodicDiscreteUpdateEvent", "DeclarePeriodicUnrestrictedUpdateEvent",
            "DeclarePeriodicPublishEvent", "DeclareInitializationDiscreteUpdateEvent",
            "DeclareInitializationUnrestrictedUpdateEvent", "DeclareVectorOutputPort",
            "DeclareAbstractOutputPort")


class BlockTimer:
    """Exclusive CPU seconds per LeafSystem of the callbacks declared inside `instrument()`."""

    def __init__(self) -> None:
        self.seconds: dict[int, float] = {}
        self.calls: dict[int, int] = {}
        self.systems: dict[int, LeafSystem] = {}
        self._stack: list[list] = []  # [system id, start of its running stretch]

    def wrap(self, system: LeafSystem, fn: Callable) -> Callable:
        key = id(system)
        self.systems[key] = system
        self.seconds.setdefault(key, 0.0)
        self.calls.setdefault(key, 0)
        stack, clock, seconds, calls = self._stack, time.process_time, self.seconds, self.calls

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            now = clock()
            if stack:  # pause the caller: only this block's own work is charged to it
                outer = stack[-1]
                seconds[outer[0]] += now - outer[1]
            frame = [key, now]
            stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                now = clock()
                seconds[key] += now - frame[1]
                calls[key] += 1
                stack.pop()
                if stack:
                    stack[-1][1] = now

        return timed

    @contextlib.contextmanager
    def instrument(self) -> Iterator[BlockTimer]:
        """While active, every LeafSystem's declared callbacks are timed (build the diagram inside)."""
        originals = {name: getattr(LeafSystem, name) for name in _DECLARE}
        timer = self

        def patched(original):
            def declare(system, *args, **kwargs):
                args = tuple(timer.wrap(system, a) if _is_callback(a) else a for a in args)
                kwargs = {k: timer.wrap(system, v) if _is_callback(v) else v for k, v in kwargs.items()}
                return original(system, *args, **kwargs)
            return declare

        try:
            for name, original in originals.items():
                setattr(LeafSystem, name, patched(original))
            yield self
        finally:
            for name, original in originals.items():
                setattr(LeafSystem, name, original)

    def by_name(self) -> dict[str, tuple[float, int]]:
        """{system name: (CPU seconds, calls)}; systems of the same name are summed."""
        out: dict[str, tuple[float, int]] = {}
        for key, system in self.systems.items():
            s, n = out.get(system.get_name(), (0.0, 0))
            out[system.get_name()] = (s + self.seconds[key], n + self.calls[key])
        return out


def _is_callback(value: object) -> bool:
    # Bound methods and functions; not the port models (BasicVector, AbstractValue) nor sizes.
    return callable(value) and (hasattr(value, "__code__") or hasattr(value, "__func__"))


def budget_table(timer: BlockTimer, sim_s: float, total_cpu_s: float, groups: dict[str, str]) -> dict[str, dict]:
    """Rows {block: {ms_per_sim_s, calls_per_sim_s}}: each timed system (renamed by `groups`, a
    map of system-name prefix to row, so e.g. the four sensors share one row), then `C++ rest`
    (total minus every timed block) and `total`."""
    rows: dict[str, list[float]] = {}
    for name, (seconds, calls) in timer.by_name().items():
        row = next((g for prefix, g in groups.items() if name.startswith(prefix)), name)
        acc = rows.setdefault(row, [0.0, 0.0])
        acc[0] += seconds
        acc[1] += calls
    timed = sum(v[0] for v in rows.values())
    out = {k: {"ms_per_sim_s": v[0] / sim_s * 1e3, "calls_per_sim_s": v[1] / sim_s}
           for k, v in sorted(rows.items(), key=lambda kv: -kv[1][0]) if v[1] > 0}
    out["C++ rest (plant, Drake sensors, loggers, framework)"] = {
        "ms_per_sim_s": (total_cpu_s - timed) / sim_s * 1e3, "calls_per_sim_s": None}
    out["total"] = {"ms_per_sim_s": total_cpu_s / sim_s * 1e3, "calls_per_sim_s": None}
    return out


# Rows of the table: system-name prefixes that share one row (the rest keep their own name).
GROUPS = {"imu": "sensors (Python: IMU, pose selector, encoders)",
          "joint_encoders": "sensors (Python: IMU, pose selector, encoders)",
          "wheel_encoders": "sensors (Python: IMU, pose selector, encoders)"}


def run_budget(scenario, robot, config, sim_s: float) -> tuple[dict[str, dict], dict[str, float]]:
    """The budget table of one closed-loop run (`simulation.build_simulation`, no Meshcat) of
    `sim_s` simulated seconds, and the loggers' cost measured alone (`logger_cost`)."""
    from hybrid_drake.app.run import make_simulator
    from hybrid_drake.diagrams.simulation import LOG_PERIOD, build_simulation

    timer = BlockTimer()
    with timer.instrument():
        sim = build_simulation(scenario, robot, config, log_period=LOG_PERIOD)
    simulator = make_simulator(sim, robot)
    for key in timer.seconds:  # count the run, not the initialisation events
        timer.seconds[key], timer.calls[key] = 0.0, 0
    start = time.process_time()
    simulator.AdvanceTo(sim_s)
    table = budget_table(timer, sim_s, time.process_time() - start, GROUPS)
    sizes = [sl.stop - sl.start for sl in sim.log.slices.values()]
    return table, logger_cost(sizes, LOG_PERIOD, sim_s)


def logger_cost(sizes: list[int], period: float, sim_s: float) -> dict[str, float]:
    """CPU ms per simulated s of signals of these sizes through a Multiplexer into one VectorLogSink
    at `period` (diagrams/signal_log.py), fed by constant sources in a diagram of their own: the
    run's logging without the rest. It leaves out Drake's per-step work for the two systems in
    the closed loop's ~3750 steps a second, so it reads low: on 15 Dec the closed-loop difference
    (trot_while_driving with and without the signal log, 3 paired runs) was 19 ms/s, and 85 ms/s
    with the 24 VectorLogSinks of before."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Multiplexer

    builder = DiagramBuilder()
    mux = builder.AddSystem(Multiplexer(sizes))
    for i, size in enumerate(sizes):
        builder.Connect(builder.AddSystem(ConstantVectorSource([0.0] * size)).get_output_port(), mux.get_input_port(i))
    LogVectorOutput(mux.get_output_port(0), builder, period)
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = time.process_time()
    simulator.AdvanceTo(sim_s)
    return {"ms_per_sim_s": (time.process_time() - start) / sim_s * 1e3, "loggers": 1, "period_s": period}


def split_cpp(table: dict[str, dict], plant_ms: float, loggers_ms: float | None) -> dict[str, dict]:
    """Splits the table's C++ rest into the plant with Drake's sensors (`plant_ms`, plant_replay.py),
    the loggers (`loggers_ms`, the difference to a run without logging) and what remains
    (framework: event dispatch, cache invalidation, pass-throughs)."""
    out = dict(table)
    rest = out.pop("C++ rest (plant, Drake sensors, loggers, framework)")["ms_per_sim_s"]
    total = out.pop("total")
    out["plant step + Drake IMU sensors (C++)"] = {"ms_per_sim_s": plant_ms, "calls_per_sim_s": None}
    if loggers_ms is not None:
        out["loggers (C++)"] = {"ms_per_sim_s": loggers_ms, "calls_per_sim_s": None}
    out["framework (C++: events, caches, pass-throughs)"] = {
        "ms_per_sim_s": rest - plant_ms - (loggers_ms or 0.0), "calls_per_sim_s": None}
    out["total"] = total
    return out


def print_budget(label: str, table: dict[str, dict]) -> None:
    total = table["total"]["ms_per_sim_s"]
    print(f"CPU budget, {label} (ms of CPU per simulated s; total {total:.0f} = {1e3 / total:.2f}x realtime "
          "on one core):")
    for name, row in table.items():
        calls = f"{row['calls_per_sim_s']:6.0f}/s" if row["calls_per_sim_s"] else " " * 8
        print(f"  {row['ms_per_sim_s']:7.1f}  {calls}  {name}")
