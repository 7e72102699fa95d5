"""Where the MPC's solve runs when it runs beside the 500 Hz loop (control/mpc_async.py).

A worker takes one problem at a time (`submit`) and hands back finished solutions (`poll`);
neither call waits for a solve. Three executions of the same `MpcSolver.solve`:
  "process": a worker process (a fresh interpreter, `python -m` this module). The problem and
    the forces go through shared memory (`SharedSlots`, a memfd both map), a byte on a socket pair
    wakes the worker, and the loop sees a finished solve by its sequence number, with no system
    call: pickling ~4 kB through the socket cost the loop 110-125 us a hand-over on this machine
    (measured in the 500 Hz tick), the shared slots ~10-20. The loop's core never runs a solve.
  "thread": a thread in the loop's process. The solve is mostly numpy on small matrices and
    Drake's OSQP call, which hold the GIL, so the loop stalls while it runs (measured in
    app/hardware_bench.py `mpc_thread_interference`); kept for the comparison.
  "inline": the solve inside `submit`, its result ready at the next `poll` (simulation-like,
    deterministic; the tests of the asynchronous block's logic use it).
A worker is a resource (like a CAN bus): what it computes is handed to the Context by the block.
"""

from __future__ import annotations

import mmap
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
from hybrid_drake.control.mpc_kernels import NU, NX
from hybrid_drake.model.plan_ports import STATE_SIZE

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


class SharedSlots:
    """The job and the result of the one solve in flight, float64 arrays in one shared memfd.

    job: [job, t_for, dt, x0 (NX), x_ref (N, STATE_SIZE), p_ref (N, 4, 3), s_ref (N, 4)]; result: [seq,
    job, t_for, dt, code, solve_ms, forces (N, 4, 3)]. One writer at a time by protocol: the loop writes
    a job only when no solve is in flight, the worker a result only for the job it was woken for, the
    sequence number last (x86 keeps stores in order; a weakly ordered CPU would need a fence)."""

    J_JOB, J_T_FOR, J_DT = range(3)
    R_SEQ, R_JOB, R_T_FOR, R_DT, R_CODE, R_SOLVE_MS = range(6)
    JOB_HEAD, RESULT_HEAD = J_DT + 1, R_SOLVE_MS + 1

    def __init__(self, n: int, fd: int | None = None):
        self.n = n
        self.job_size = self.JOB_HEAD + NX + n * (STATE_SIZE + NU + 4)
        size = 8 * (self.job_size + self.RESULT_HEAD + NU * n)
        if fd is None:
            fd = os.memfd_create("hybrid-drake-mpc")
            os.ftruncate(fd, size)
        self.fd = fd
        self._map = mmap.mmap(fd, size)
        buf = np.frombuffer(self._map, dtype=np.float64)
        self.job, self.result = buf[:self.job_size], buf[self.job_size:]
        a = self.JOB_HEAD
        self.x0 = self.job[a:a + NX]
        a += NX
        self.x_ref = self.job[a:a + STATE_SIZE * n].reshape(n, STATE_SIZE)
        a += STATE_SIZE * n
        self.p_ref = self.job[a:a + NU * n].reshape(n, 4, 3)
        a += NU * n
        self.s_ref = self.job[a:a + 4 * n].reshape(n, 4)
        self.forces = self.result[self.RESULT_HEAD:].reshape(n, 4, 3)

    def write_job(self, job: MpcJob) -> None:
        self.job[self.J_JOB], self.job[self.J_T_FOR], self.job[self.J_DT] = job.job, job.t_for, job.dt
        self.x0[:], self.x_ref[:], self.p_ref[:], self.s_ref[:] = job.x0, job.x_ref, job.p_ref, job.s_ref

    def read_job(self) -> MpcJob:
        return MpcJob(int(self.job[self.J_JOB]), float(self.job[self.J_T_FOR]), self.x0.copy(), self.x_ref.copy(),
                      self.p_ref.copy(), self.s_ref.copy(), float(self.job[self.J_DT]))

    def write_result(self, r: MpcResult) -> None:
        res = self.result
        res[self.R_JOB], res[self.R_T_FOR], res[self.R_DT] = r.job, r.t_for, r.dt
        res[self.R_CODE], res[self.R_SOLVE_MS] = r.code, r.solve_ms
        self.forces[:] = r.forces
        res[self.R_SEQ] += 1.0  # last: the loop reads a result whose sequence number it has not seen

    def seq(self) -> float:
        return float(self.result[self.R_SEQ])

    def read_result(self) -> MpcResult:
        res = self.result
        return MpcResult(int(res[self.R_JOB]), float(res[self.R_T_FOR]), float(res[self.R_DT]), self.forces.copy(),
                         int(res[self.R_CODE]), float(res[self.R_SOLVE_MS]))

    def close(self) -> None:
        try:
            self._map.close()
        except BufferError:  # a view still exported (a caller holds one): the map goes with the process
            pass
        os.close(self.fd)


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
            self._slots = SharedSlots(config.horizon_steps)
            self._seen = self._slots.seq()
            self._proc = subprocess.Popen([sys.executable, "-m", "hybrid_drake.control.mpc_worker",
                                           str(child.fileno()), str(self._slots.fd)],
                                          pass_fds=(child.fileno(), self._slots.fd),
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
            self._slots.write_job(job)
            try:
                self._conn.send_bytes(b"j")  # wake the worker: the job is in the shared slots
            except OSError:
                pass  # a dead worker: no result will come, the block reports it late
        return True

    def poll(self) -> MpcResult | None:
        """The newest finished solution since the last call (older ones are dropped), or None."""
        if self.mode == "process":
            seq = self._slots.seq()
            if seq == self._seen:
                return None
            self._seen = seq
            self._done.append(self._slots.read_result())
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
            self._slots.close()


def _worker_main(fd: int, slots_fd: int) -> None:
    try:  # started from a loop that may run SCHED_FIFO: build at normal priority, then take ours
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
    conn = Connection(fd)
    robot_name, config, fifo_priority = conn.recv()
    from hybrid_drake.model.robot_model import RobotModel

    solver = MpcSolver(RobotModel.load(robot_name), config)
    slots = SharedSlots(config.horizon_steps, slots_fd)
    if fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
        except OSError:
            pass  # normal scheduling: a late solve is counted by the block
    conn.send("ready")
    try:
        while True:
            conn.recv_bytes()  # woken: a job is in the slots
            slots.write_result(solve_job(solver, slots.read_job()))
    except (EOFError, OSError):
        pass  # the loop is gone


if __name__ == "__main__":
    # Through the package's module, not this __main__ copy (one set of classes).
    from hybrid_drake.control import mpc_worker

    mpc_worker._worker_main(int(sys.argv[1]), int(sys.argv[2]))
