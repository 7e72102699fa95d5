"""WBIC tick benchmark (issue targets: p50 <= 0.4 ms, p99 <= 1 ms on one core).

`bench_wbic()` times `WbicSolver.tick` plus building pinocchio's q, v in place (what the LeafSystem
does per tick) for a trot schedule (two legs in contact, two swinging) and for all four legs in
contact, around a standing pose with small perturbations so every tick solves a fresh problem.
p50_ms/p99_ms are wall time (as before); cpu_p50_ms is process CPU time (what a loaded machine moves
least) and cold_cpu_p50_ms the same with the caches flushed before each tick (8 MB written), a
stand-in for the closed loop, where the plant and fifteen other blocks run between two WBIC ticks.
BLAS is pinned to one thread: set OPENBLAS_NUM_THREADS=1 before numpy loads (this module sets it
when run as a script, `python -m hybrid_drake.control.wbic_bench`); threaded small products stall
for milliseconds on a loaded 2-core machine.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # effective only if numpy is not loaded yet

import time  # noqa: E402

import numpy as np  # noqa: E402

from hybrid_drake.config.locomotion_config import WbicConfig  # noqa: E402
from hybrid_drake.control.wbic import QP_FAILED, WbicSolver  # noqa: E402
from hybrid_drake.control.wbic_tasks import configuration_into  # noqa: E402
from hybrid_drake.model import kinematics  # noqa: E402
from hybrid_drake.model.constants import GRAVITY  # noqa: E402
from hybrid_drake.model.estimated_state import ANGULAR_VELOCITY_B, VELOCITY, EstimatedState, initial_estimate  # noqa: E402
from hybrid_drake.model.layout import field_indices  # noqa: E402
from hybrid_drake.model.plan_ports import CMD_P, CMD_P_DOT, COMMAND_SIZE  # noqa: E402
from hybrid_drake.model.robot_model import RobotModel  # noqa: E402

E = field_indices(EstimatedState)
SCHEDULES = {"trot": np.array([1, 0, 0, 1]), "stand": np.array([1, 1, 1, 1])}


def bench_wbic(n: int = 2000, robot_name: str = "wheeled_mini_cheetah", seed: int = 0) -> dict[str, dict[str, float]]:
    """{schedule: {p50_ms, p99_ms, cpu_p50_ms, cold_cpu_p50_ms, qp_failures}} over n ticks each (after 50
    warm-up ticks)."""
    robot = RobotModel.load(robot_name)
    solver = WbicSolver(robot, WbicConfig())
    h = robot.params.default_height
    q_leg0 = kinematics.inverse_kinematics(robot.leg_geometry, robot.default_stance(h))[0].ravel()
    rng = np.random.default_rng(seed)
    mg = robot.total_mass * GRAVITY
    out = {}
    wb = solver.wb
    flush = np.zeros(1 << 20)  # 8 MB
    for name, contact in SCHEDULES.items():
        contact = contact.astype(float)
        f_cmd = np.outer(contact, [0.0, 0.0, mg / contact.sum()])
        row = {}
        for cold in (False, True):
            wall, cpu, failures = [], [], 0
            for k in range(n + 50):
                est = initial_estimate()
                est[E.z] = h + rng.normal(0, 0.005)
                est[VELOCITY] = rng.normal(0, 0.1, 3)
                est[ANGULAR_VELOCITY_B] = rng.normal(0, 0.2, 3)
                q_leg = q_leg0 + rng.normal(0, 0.02, 12)
                qd_leg = rng.normal(0, 0.5, 12)
                wheel = rng.normal(0, 5.0, 4)
                x_cmd = np.zeros(COMMAND_SIZE)
                x_cmd[CMD_P + 2], x_cmd[CMD_P_DOT] = h, 0.5  # z at h, driving at 0.5 m/s
                wb.update(*wb.configuration(est, q_leg0, np.zeros(12), np.zeros(4)))
                feet = np.array([wb.contact_point(i) for i in range(4)]) + [0.0, 0.0, 0.03]
                z = np.zeros((4, 3))
                if cold:
                    flush += 1.0
                start, start_cpu = time.perf_counter(), time.process_time()
                configuration_into(est, q_leg, qd_leg, wheel, wb._q0, wb.q_leg, wb.v_leg, wb.v_wheel, wb.q, wb.v)
                code = solver.tick(wb.q, wb.v, contact, x_cmd, feet, z, z, f_cmd, 0)
                if k >= 50:
                    cpu.append(time.process_time() - start_cpu)
                    wall.append(time.perf_counter() - start)
                    failures += code == QP_FAILED
            if cold:
                row["cold_cpu_p50_ms"] = float(np.percentile(cpu, 50) * 1e3)
            else:
                t = np.array(wall) * 1e3
                row.update(p50_ms=float(np.percentile(t, 50)), p99_ms=float(np.percentile(t, 99)),
                           cpu_p50_ms=float(np.percentile(cpu, 50) * 1e3), qp_failures=failures)
        out[name] = row
    return out


if __name__ == "__main__":
    for schedule, row in bench_wbic().items():
        print(f"{schedule:6s} p50 {row['p50_ms']:.3f} ms  p99 {row['p99_ms']:.3f} ms  "
              f"CPU p50 {row['cpu_p50_ms']:.3f} ms  cold CPU p50 {row['cold_cpu_p50_ms']:.3f} ms  "
              f"qp failures {row['qp_failures']}")
