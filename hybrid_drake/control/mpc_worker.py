"""Where the MPC's solve runs when it runs beside the 500 Hz loop (control/mpc_async.py).

A worker takes one problem at a time (`submit`) and hands back finished solutions (`poll`);
neither call waits for a solve. Three executions of the same `MpcSolver.solve`:
  "process": a worker process (a fresh interpreter, `python -m` this module) over a socket
    pair: the problem out (~4 kB of arrays), the forces back. The loop's core never runs a solve.
  "thread": a thread in the loop's process. The solve is mostly numpy on small matrices and
    Drake's OSQP call, which hold the GIL, so the loop stalls while it runs (measured in
    app/hardware_bench.py `mpc_thread_interference`); kept for the comparison.
  "inline": the solve inside `submit`, its result ready at the next `poll` (simulation-like,
    deterministic; the tests of the asynchronous block's logic use it).
A worker is a resource (like a CAN bus): what it computes is handed to the Context by the block.
"""

from __future__ import annotations

import os
import queue
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection

import numpy as np

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control.mpc import FAULT_CAUSES, MpcSolver

READY_TIMEOUT = 120.0  # s: the worker imports Drake and builds the whole-body model


@dataclass
class MpcJob:
    job: int  # running number
    t_for: float  # the loop time the problem's x0 is the estimate of
    x0: np.ndarray
    x_ref: np.ndarray
    p_ref: np.ndarray
    s_ref: np.ndarray
    dt: float


@dataclass
class MpcResult:
    job: int
    t_for: float
    dt: float
    forces: np.ndarray  # (N, 4, 3) in G, zeros on a failure
    code: int  # 0 ok, else 1 + index into mpc.FAULT_CAUSES
    solve_ms: float  # CPU time of the solve where it ran


def solve_job(solver: MpcSolver, job: MpcJob) -> MpcResult:
    t0 = time.thread_time()
    sol = solver.solve(job.x0, job.x_ref, job.p_ref, job.s_ref, job.dt)
    t1 = time.thread_time()
    code = 0 if sol.ok else 1 + FAULT_CAUSES.index(sol.cause)
    return MpcResult(job.job, job.t_for, job.dt, sol.forces, code, 1e3 * (t1 - t0))


class MpcWorker:
    """See the module docstring. `busy`: a submitted problem has not come back yet."""

    def __init__(self, robot_name: str, config: MpcConfig, mode: str = "process", fifo_priority: int = 0):
        if mode not in ("process", "thread", "inline"):
            raise ValueError(f"unknown MPC execution {mode!r}")
        self.mode = mode
        self.busy = False
        self._done: list[MpcResult] = []
        if mode == "process":
            host, child = socket.socketpair()
            self._proc = subprocess.Popen([sys.executable, "-m", "hybrid_drake.control.mpc_worker",
                                           str(child.fileno())], pass_fds=(child.fileno(),),
                                          stdin=subprocess.DEVNULL, start_new_session=True)
            child.close()
            self._conn = Connection(host.detach())
            self._conn.send((robot_name, config, fifo_priority))
            if not self._conn.poll(READY_TIMEOUT) or self._conn.recv() != "ready":
                self.close()
                raise RuntimeError(f"the MPC worker process was not ready within {READY_TIMEOUT:.0f} s")
            return
        from hybrid_drake.model.robot_model import RobotModel

        self._solver = MpcSolver(RobotModel.load(robot_name), config)
        if mode == "thread":
            self._jobs: queue.Queue = queue.Queue()
            self._lock = threading.Lock()
            self._thread = threading.Thread(target=self._thread_main, name="mpc-worker", daemon=True)
            self._thread.start()

    def _thread_main(self) -> None:
        while (job := self._jobs.get()) is not None:
            result = solve_job(self._solver, job)
            with self._lock:
                self._done.append(result)

    def submit(self, job: MpcJob) -> bool:
        """Hands `job` to the worker; False (and nothing sent) while the previous one runs."""
        if self.busy:
            return False
        self.busy = True
        if self.mode == "inline":
            self._done.append(solve_job(self._solver, job))
        elif self.mode == "thread":
            self._jobs.put(job)
        else:
            try:
                self._conn.send(job)
            except OSError:
                pass  # a dead worker: no result will come, the block reports it late
        return True

    def poll(self) -> MpcResult | None:
        """The newest finished solution since the last call (older ones are dropped), or None."""
        if self.mode == "process":
            try:
                while self._conn.poll(0.0):
                    self._done.append(self._conn.recv())
            except (EOFError, OSError):
                pass
        if self.mode == "thread":
            with self._lock:
                done, self._done = self._done, []
        else:
            done, self._done = self._done, []
        if not done:
            return None
        self.busy = False
        return done[-1]

    def close(self) -> None:
        if self.mode == "thread":
            self._jobs.put(None)
            self._thread.join(5.0)
        elif self.mode == "process":
            self._conn.close()
            if self._proc.poll() is None:
                self._proc.kill()
            self._proc.wait(5.0)


def _worker_main(fd: int) -> None:
    try:  # started from a loop that may run SCHED_FIFO: build at normal priority, then take ours
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
    conn = Connection(fd)
    robot_name, config, fifo_priority = conn.recv()
    from hybrid_drake.model.robot_model import RobotModel

    solver = MpcSolver(RobotModel.load(robot_name), config)
    if fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
        except OSError:
            pass  # normal scheduling: a late solve is counted by the block
    conn.send("ready")
    try:
        while True:
            conn.send(solve_job(solver, conn.recv()))
    except (EOFError, OSError):
        pass  # the loop is gone


if __name__ == "__main__":
    # Through the package's module, not this __main__ copy: results must pickle as mpc_worker.MpcResult.
    from hybrid_drake.control import mpc_worker

    mpc_worker._worker_main(int(sys.argv[1]))
