"""What the OS gives the 500 Hz loop: SCHED_FIFO, CPU affinity and a CPU wake-up latency bound
(PM QoS, /dev/cpu_dma_latency) when permitted.

Applied on the robot and against the simulated robot in its own process (`--bus virtual`), not
in lock-step (`--bus virtual-lockstep` runs the simulated robot in the loop's process, and a
real-time class would hand it to the physics too); the run summary says what the loop got, and a
refusal is a clear warning, not an error: the deadline watchdog still guards.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

PM_QOS_DEVICE = "/dev/cpu_dma_latency"  # the kernel's CPU latency request: held while the file is open


@dataclass
class RealtimeConfig:
    fifo_priority: int = 0  # 1..98: SCHED_FIFO at this priority (needs CAP_SYS_NICE or an rtprio limit); 0: normal
    cpus: list[int] = field(default_factory=list)  # CPUs the process may run on (isolcpus ones, say); empty: all
    # >= 0: while the loop runs, hold the CPUs' wake-up latency to this many us (PM QoS; idle CPUs
    # stay in idle states that wake within it; cyclictest asks for 0); -1: leave the idle states be.
    cpu_wakeup_latency_us: int = -1

    def check(self) -> list[tuple[str, str]]:
        out = [] if 0 <= self.fifo_priority <= 98 else [("fifo_priority", "must be in [0, 98] (0: normal)")]
        if not -1 <= self.cpu_wakeup_latency_us <= 100_000:
            out.append(("cpu_wakeup_latency_us", "must be in [0, 100000] us, or -1 (leave the idle states be)"))
        n = os.cpu_count() or 1
        if any(not 0 <= c < n for c in self.cpus) or len(set(self.cpus)) != len(self.cpus):
            out.append(("cpus", f"must be distinct CPU numbers in [0, {n - 1}]"))
        return out


def mpc_worker_priority(loop_priority: int) -> int:
    """The MPC worker's SCHED_FIFO priority: just below the loop's (0, normal, when the loop has none)."""
    return max(0, loop_priority - 5)


@contextmanager
def realtime(cfg: RealtimeConfig, apply: bool) -> Iterator[dict]:
    """Asks for what `cfg` says (if `apply`), yields what was got, restores it afterwards."""
    got: dict = {"scheduler": "normal", "cpus": "all", "warnings": []}
    old_sched = os.sched_getscheduler(0)
    old_param = os.sched_getparam(0)
    old_cpus = os.sched_getaffinity(0)
    qos = None
    try:
        if not apply:
            got["scheduler"] = "normal (not applied in lock-step)"
        else:
            if cfg.cpus:
                try:
                    os.sched_setaffinity(0, cfg.cpus)
                    got["cpus"] = sorted(os.sched_getaffinity(0))
                except OSError as err:
                    got["warnings"].append(f"CPU affinity {cfg.cpus} refused ({err.strerror}): running on all CPUs")
            if cfg.fifo_priority > 0:
                try:
                    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.fifo_priority))
                    got["scheduler"] = f"SCHED_FIFO {cfg.fifo_priority}"
                except OSError as err:
                    got["warnings"].append(f"SCHED_FIFO {cfg.fifo_priority} refused ({err.strerror}; needs "
                                           "CAP_SYS_NICE or an rtprio limit): normal scheduling, expect jitter")
            if cfg.cpu_wakeup_latency_us >= 0:
                try:
                    qos = os.open(PM_QOS_DEVICE, os.O_WRONLY)
                    os.write(qos, struct.pack("i", cfg.cpu_wakeup_latency_us))
                    got["cpu_wakeup_latency"] = f"{cfg.cpu_wakeup_latency_us} us"
                except OSError as err:
                    got["warnings"].append(f"CPU wake-up latency {cfg.cpu_wakeup_latency_us} us refused "
                                           f"({PM_QOS_DEVICE}: {err.strerror}; needs root): idle CPUs may "
                                           "wake late, expect deadline misses")
        yield got
    finally:
        if qos is not None:
            os.close(qos)  # the request ends with the file
        if apply:
            try:
                os.sched_setscheduler(0, old_sched, old_param)
                os.sched_setaffinity(0, old_cpus)
            except OSError:
                pass  # a process that may not drop back ends soon anyway
