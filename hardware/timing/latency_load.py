"""The controller's load for the latency check (`--latency-check S --with-load`): the machine's floor
under the load shape of a `--bus virtual` run, with nothing of the controller in it.

The loop spins for the tick's CPU time in each of its slots, and two neighbour processes do what the
virtual robot and the MPC worker do to the CPUs: spin for their work in each of their periods, at
their SCHED_FIFO priorities. Like stress-ng beside cyclictest, but shaped as this controller's
run, so the misses it counts are what any implementation of that loop would meet on this machine
(timer and wake-up latency, the other tasks' share of the CPUs, a virtual CPU the host did not run).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from dataclasses import dataclass

import numpy as np

from hybrid_drake.hardware.robot.safety import skipped_periods
from hybrid_drake.hardware.robot.session import sleep_until

# The figures of the shape, measured on the virtual bus with the full controller (hardware/README.md,
# the 15 Dec "Done when" runs: `hybrid-drake hardware ... --bus virtual --commands
# hardware/trot_then_drive.yaml --duration 60`).
LOOP_WORK_S = 1.0e-3  # the tick's CPU time, p50 0.93-1.02 ms in the runs
ROBOT_DUTY = 0.70  # the virtual robot's CPU per robot second, 0.65-0.91 (one plant step per period)
MPC_SOLVE_S = 2.0e-3  # the MPC worker's solve, mean 1.91-2.05 ms, one per MPC period
MPC_HZ = 80.0  # thesis 5.5: the MPC at 80 Hz
READY_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class Duty:
    """A periodic task: `work_s` of spinning every `period_s`, at SCHED_FIFO `priority` (0: normal)."""

    name: str
    period_s: float
    work_s: float
    priority: int


def neighbours(plant_time_step: float, robot_priority: int, mpc_priority: int) -> list[Duty]:
    """The virtual robot (one plant step a period) and the MPC worker, at the priorities the run gives them."""
    return [Duty("virtual robot", plant_time_step, ROBOT_DUTY * plant_time_step, robot_priority),
            Duty("MPC worker", 1.0 / MPC_HZ, MPC_SOLVE_S, mpc_priority)]


def spin_until(wall: float) -> None:
    """Busy CPU time until perf_counter reads `wall` (the work of a tick, without its allocations)."""
    clock = time.perf_counter
    while clock() < wall:
        pass


def duty_loop(duty: Duty, seconds: float) -> dict:
    """Runs `duty` for `seconds` on its own schedule, a late wake-up dropping the slots it missed
    (as the hardware loop does). {ticks, wake_p99_ms, wake_max_ms, late} with `late` the wake-ups
    more than a period after their slot."""
    n = max(1, int(seconds / duty.period_s))
    late = np.empty(n)
    slot = time.perf_counter() + duty.period_s
    for k in range(n):
        sleep_until(slot)
        woke = time.perf_counter()
        late[k] = woke - slot
        spin_until(woke + duty.work_s)
        slot += duty.period_s * (1 + skipped_periods(late[k], duty.period_s))  # the loop's own rule
    ms = late * 1e3
    return {"ticks": n, "wake_p99_ms": float(np.percentile(ms, 99)), "wake_max_ms": float(ms.max()),
            "late": int((late > duty.period_s).sum())}


def _duty_main(duty: Duty, seconds: float, conn) -> None:
    got = "normal"
    if duty.priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(duty.priority))
            got = f"SCHED_FIFO {duty.priority}"
        except OSError as err:
            got = f"normal (SCHED_FIFO {duty.priority} refused: {err.strerror})"
    conn.send(got)
    conn.recv()  # go
    conn.send(duty_loop(duty, seconds))


class Load:
    """The neighbour processes of a latency check: started (and ready) on entry, each running for
    `seconds` once `go()` is called, stopped on exit whatever happens."""

    def __init__(self, duties: list[Duty], seconds: float):
        self.duties, self.seconds = duties, seconds
        self._procs: list = []
        self._conns: list = []
        self.scheduling: list[str] = []

    def __enter__(self) -> Load:
        ctx = mp.get_context("spawn")  # a fresh interpreter: not the caller's scheduling or threads
        try:
            for duty in self.duties:
                here, there = ctx.Pipe()
                proc = ctx.Process(target=_duty_main, args=(duty, self.seconds, there), daemon=True)
                proc.start()
                self._procs.append(proc)
                self._conns.append(here)
            for duty, conn in zip(self.duties, self._conns, strict=True):
                if not conn.poll(READY_TIMEOUT_S):
                    raise RuntimeError(f"the latency check's {duty.name} load did not start")
                self.scheduling.append(conn.recv())
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def go(self) -> None:
        for conn in self._conns:
            conn.send("go")

    def results(self) -> list[dict]:
        """Each neighbour's duty_loop figures (waits for them to finish their `seconds`)."""
        out = []
        for duty, conn in zip(self.duties, self._conns, strict=True):
            ok = conn.poll(self.seconds + READY_TIMEOUT_S)
            out.append(conn.recv() if ok else {"error": f"{duty.name} load did not report"})
        return out

    def __exit__(self, *exc) -> None:
        for proc in self._procs:
            if proc.is_alive():
                proc.terminate()
            proc.join(5.0)
        for conn in self._conns:
            conn.close()


def format_neighbours(duties: list[Duty], scheduling: list[str], results: list[dict]) -> list[str]:
    lines = []
    for duty, got, r in zip(duties, scheduling, results, strict=True):
        head = f"load: {duty.name}, {duty.work_s * 1e3:.2f} ms every {duty.period_s * 1e3:.2f} ms, {got}"
        if "error" in r:
            lines.append(f"{head}: {r['error']}")
        else:
            lines.append(f"{head}: wake-up p99 {r['wake_p99_ms']:.3f} ms, max {r['wake_max_ms']:.3f} ms, "
                         f"{r['late']} of {r['ticks']} more than a period late")
    return lines
