"""MpcAsync (the MPC beside the 500 Hz loop) and its workers: the same forces as the synchronous
block and as MpcSolver itself, forces shifted along the solution to now, late solves counted."""

from __future__ import annotations

import os
import time
import unittest

import numpy as np
import test_mpc as tm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control.mpc import MpcSolver
from hybrid_drake.control.mpc_async import T_FOR, MpcAsync, force_at, job_from_inputs
from hybrid_drake.control.mpc_system import Mpc
from hybrid_drake.control.mpc_worker import MpcResult, MpcWorker, SharedSlots
from hybrid_drake.model.plan_ports import BodyPlan, FeetPlan

N = tm.N


def inputs(dt: float = tm.DT) -> dict[str, np.ndarray]:
    _, x_ref, p_ref = tm.plan(0.5)
    z3 = np.zeros(3)
    body = BodyPlan(x_ref, tm.trot_schedule(N), dt, np.zeros(18), z3, z3, z3, z3, np.ones(4), np.zeros(4),
                    np.full(4, 0.2), np.full(4, 0.2)).pack()
    feet = FeetPlan(p_ref, np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros(4)).pack()
    return {"body_plan": body, "feet_plan": feet, "estimated_state": tm.MpcSystemTest.estimate(None)}


def run(system, duration: float, dt: float = tm.DT):
    builder = DiagramBuilder()
    builder.AddSystem(system)
    for name, value in inputs(dt).items():
        builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(), system.GetInputPort(name))
    sim = Simulator(builder.Build())
    sim.AdvanceTo(duration)
    return system.GetMyContextFromRoot(sim.get_context())


class FakeWorker:
    """Finishes a problem after `delay` polls; step k of its solution carries forces k + 1."""

    mode = "fake"

    def __init__(self, delay: int):
        self.delay, self.busy, self.job, self.polls, self.submitted = delay, False, None, 0, []

    def submit(self, job) -> bool:
        if self.busy:
            return False
        self.busy, self.job, self.polls = True, job, 0
        self.submitted.append(job.t_for)
        return True

    def poll(self):
        if not self.busy:
            return None
        self.polls += 1
        if self.polls < self.delay:
            return None
        self.busy = False
        forces = np.repeat(np.arange(1.0, N + 1.0)[:, None, None], 4, axis=1).repeat(3, axis=2)
        return MpcResult(self.job.job, self.job.t_for, self.job.dt, forces, 0, 1.0)


class MpcAsyncTest(unittest.TestCase):
    def test_inline_gives_the_synchronous_blocks_forces(self):
        cfg = MpcConfig()
        sync = run(Mpc(tm.ROBOT, cfg, 80.0, offset_s=1e-4), 0.1)
        block = MpcAsync(tm.ROBOT, cfg, MpcWorker(tm.ROBOT.name, cfg, "inline"), 80.0, 500.0, offset_s=1e-4)
        ctx = run(block, 0.1)
        want = sync.get_discrete_state(0).get_value()
        np.testing.assert_allclose(block.GetOutputPort("mpc_forces").Eval(ctx), want, rtol=0, atol=1e-9)
        self.assertEqual(block.GetOutputPort("fault").Eval(ctx)[0], 0.0)
        s = block.stats(ctx)
        self.assertEqual((s["late"], s["failed"]), (0.0, 0.0))
        self.assertEqual(s["submitted"], 8.0)  # 80 Hz over 0.1 s

    def test_process_worker_returns_the_solvers_solution(self):
        cfg = MpcConfig()
        v = inputs()
        job = job_from_inputs(N, v["body_plan"], v["feet_plan"], v["estimated_state"], 7, 0.25)
        want = MpcSolver(tm.ROBOT, cfg).solve(job.x0, job.x_ref, job.p_ref, job.s_ref, job.dt)
        worker = MpcWorker(tm.ROBOT.name, cfg, "process")
        try:
            self.assertTrue(worker.submit(job))
            self.assertFalse(worker.submit(job))  # one at a time
            deadline = time.monotonic() + 60.0
            while (res := worker.poll()) is None and time.monotonic() < deadline:
                time.sleep(0.001)
        finally:
            worker.close()
        self.assertEqual((res.job, res.t_for, res.code), (7, 0.25, 0))
        np.testing.assert_allclose(res.forces, want.forces, rtol=0, atol=1e-9)
        self.assertGreater(res.solve_ms, 0.0)

    def test_shared_slots_carry_a_job_and_a_result_between_two_mappings(self):
        v = inputs()
        job = job_from_inputs(N, v["body_plan"], v["feet_plan"], v["estimated_state"], 3, 0.5)
        loop = SharedSlots(N)
        worker = SharedSlots(N, os.dup(loop.fd))  # the worker maps the same memfd
        try:
            loop.write_job(job)
            got = worker.read_job()
            self.assertEqual((got.job, got.t_for, got.dt), (3, 0.5, job.dt))
            for name in ("x0", "x_ref", "p_ref", "s_ref"):
                np.testing.assert_array_equal(getattr(got, name), getattr(job, name))
            seen = loop.seq()
            forces = np.arange(N * 12.0).reshape(N, 4, 3)
            worker.write_result(MpcResult(3, 0.5, job.dt, forces, 2, 1.5))
            self.assertEqual(loop.seq(), seen + 1.0)  # a new result, by its sequence number
            r = loop.read_result()
            self.assertEqual((r.job, r.t_for, r.code, r.solve_ms), (3, 0.5, 2, 1.5))
            np.testing.assert_array_equal(r.forces, forces)
            worker.forces[:] = 0.0  # the next result overwrites the slot
            self.assertEqual(r.forces[1, 0, 0], 12.0)  # a copy, not a view of it
        finally:
            worker.close()
            loop.close()

    def test_forces_follow_the_solution_to_now_and_late_solves_are_counted(self):
        # A solve that takes 10 polls (18 ms at 500 Hz: the first is in the submitting tick) against
        # a 12.5 ms MPC period: every other period finds it still running (late).
        worker = FakeWorker(delay=10)
        block = MpcAsync(tm.ROBOT, MpcConfig(), worker, 80.0, 500.0, offset_s=0.0)
        ctx = run(block, 0.2, dt=0.01)
        s = block.stats(ctx)
        self.assertGreater(s["late"], 0.0)
        # One per MPC period: 0, 12.5 ms, ..., 187.5 ms (an event at 0.2 s itself runs in the next step).
        self.assertEqual(s["submitted"] + s["late"], 16.0)
        self.assertGreater(s["shifted"], 0.0)
        t = 0.198  # the last update (the one at 0.2 s runs in the next step)
        t_for = ctx.get_discrete_state(block._traj).get_value()[T_FOR]  # the newest finished solution's
        self.assertIn(t_for, worker.submitted)
        k = int(np.floor((t - t_for) / 0.01 + 1e-9))
        self.assertGreaterEqual(k, 1)
        np.testing.assert_allclose(block.GetOutputPort("mpc_forces").Eval(ctx), [k + 1.0] * 12 + [1.0])
        # A solution is used until the next one is in: 18 ms (nine ticks) after the next's t_for.
        sub = worker.submitted
        longest = max(b + 0.016 - a for a, b in zip(sub[:-1], sub[1:], strict=True))
        self.assertAlmostEqual(s["age_max_ms"], 1e3 * longest, delta=1e-6)

    def test_no_plan_yet_carries_the_weight_without_a_problem(self):
        worker = FakeWorker(delay=1)
        ctx = run(MpcAsync(tm.ROBOT, MpcConfig(), worker, 80.0, 500.0), 0.05, dt=0.0)
        self.assertEqual(worker.submitted, [])
        forces = ctx.get_discrete_state(0).get_value()
        sync = run(Mpc(tm.ROBOT, MpcConfig(), 80.0), 0.05, dt=0.0).get_discrete_state(0).get_value()
        self.assertEqual(forces[-1], 0.0)
        np.testing.assert_allclose(forces, sync, rtol=0, atol=1e-12)  # the same stance forces
        self.assertGreater(forces[2::3].sum(), 100.0)

    def test_force_at_clips_to_the_horizon(self):
        traj = np.arange(N, dtype=float)[:, None].repeat(12, axis=1)
        self.assertEqual(force_at(traj, 1.0, 0.05, 1.0)[1], 0)
        self.assertEqual(force_at(traj, 1.0, 0.05, 1.0999)[1], 1)
        self.assertEqual(force_at(traj, 1.0, 0.05, 1.1)[1], 2)
        self.assertEqual(force_at(traj, 1.0, 0.05, 99.0)[1], N - 1)
        self.assertEqual(force_at(traj, 1.0, 0.05, 0.5)[1], 0)  # from the future (clock skew): the first


if __name__ == "__main__":
    unittest.main()
