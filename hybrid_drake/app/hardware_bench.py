"""Loop timing benchmarks: the hardware diagram at its configured rate against the simulated robot.

`run_loop_benchmark(seconds)` runs the bundled configuration against the simulated robot in
real time, in lock-step (paced on the loop clock, which leaves out the simulated robot's own
computation; see session.LoopClock), and reports the loop period's p50/p99, jitter and misses.

`run_timing_budget(...)` is issue 15's table: one run of the controller (stand/hold, or the full
driving-stepping controller of a timeline file) against the robot in its own process
(`virtual`) or in lock-step, optionally beside a CPU-bound neighbour process; the deadline
watchdog counts misses but does not stop the run (max_missed_deadlines 10^6), so the figures
cover the whole run: tick CPU and span p50/p99/max, period p50/p99/max, misses per minute,
MPC solution age at use, the machine's load. `mpc_thread_interference` measures whether a thread
would do for the MPC (the GIL).

`run_link_benchmark(seconds, link)` measures the two sides of the CAN links alone, in one process
and without a controller: a host sending one period's 16 command frames every 2 ms of robot time
(the loop's `command_frames` and `send_frames`) and reading and decoding the replies (what
RobotHardware's tick does), and the virtual robot answering them. It reports the host's CAN I/O
CPU per tick and the robot's CPU per robot second (thread CPU time, so neighbours do not count).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import threading
import time

from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config, with_timeline
from hybrid_drake.model.constants import GRAVITY


def run_loop_benchmark(seconds: float = 3.0, config_path: str | None = None) -> dict:
    """{rate_hz, period_ms_p50, period_ms_p99, period_ms_max, jitter_ms_std, deadline_misses, faults, ...}."""
    from hybrid_drake.diagrams.hardware import run_session

    cfg = load_hardware_config(config_path or bundled_config_path())
    cfg = dataclasses.replace(cfg, realtime_rate=1.0)
    summary = run_session(cfg, "virtual-lockstep", seconds)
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


def run_timing_budget(seconds: float, bus: str = "virtual", commands: str | None = None,
                      neighbour: bool = False, mpc_execution: str | None = None,
                      config_path: str | None = None) -> dict:
    """One row of the timing table (see the module docstring); `config_path` defaults to the bundled
    hardware config (another one measures, e.g., its `virtual:` robot's tire or plant step)."""
    from hybrid_drake.diagrams.hardware import run_session

    cfg = load_hardware_config(config_path or bundled_config_path())
    if commands:
        cfg = with_timeline(cfg, commands)
    if mpc_execution:
        cfg = dataclasses.replace(cfg, mpc_execution=mpc_execution)
    cfg = dataclasses.replace(cfg, realtime_rate=1.0,
                              safety=dataclasses.replace(cfg.safety, max_missed_deadlines=1_000_000))
    hog = subprocess.Popen([sys.executable, "-c", "while 1: pass"]) if neighbour else None
    try:
        load0 = os.getloadavg()[0]
        summary = run_session(cfg, bus, seconds)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    t, loop = summary.get("timing", {}), summary.get("loop", {})
    keys = ("tick_cpu_p50_ms", "tick_cpu_p99_ms", "tick_cpu_max_ms", "tick_span_p50_ms", "tick_span_p99_ms",
            "tick_span_max_ms", "p50_ms", "p99_ms", "max_ms", "deadline_misses", "misses_per_min", "overruns")
    mpc = loop.get("mpc", {})
    return {"bus": bus, "controller": "locomotion" if cfg.locomotion else "hold",
            "mpc": mpc.get("execution", cfg.mpc_execution if cfg.locomotion else None),
            "neighbour": neighbour, "load_1min_before": round(load0, 2), "load_1min_after": os.getloadavg()[0],
            "loop_s": loop.get("duration_s"), **{k: t.get(k) for k in keys},
            "mpc_age_p50_ms": mpc.get("age_p50_ms"), "mpc_age_p99_ms": mpc.get("age_p99_ms"),
            "mpc_age_max_ms": mpc.get("age_max_ms"), "mpc_late": mpc.get("late"), "mpc_solves": mpc.get("submitted"),
            "mpc_solve_ms_mean": mpc.get("solve_ms_mean"), "gc": loop.get("gc"),
            "faults": [f["cause"][:80] for f in summary["faults"]][:3], "robot": summary.get("virtual", {}),
            "scheduler": summary.get("realtime", {}).get("scheduler")}


def run_link_benchmark(seconds: float = 3.0, link: str = "udp_multicast") -> dict:
    """See the module docstring; `link`: "udp_multicast" (the separate-process form's links, both
    ends here) or "virtual" (python-can's virtual bus, the lock-step form)."""
    import numpy as np

    from hybrid_drake.hardware.protocols.can_io import recv_batch
    from hybrid_drake.hardware.protocols.imu import SimulatedImu
    from hybrid_drake.hardware.robot.drives import Drives
    from hybrid_drake.hardware.robot.hardware_status import send_frames
    from hybrid_drake.hardware.robot.session import close_buses, new_virtual_prefix, open_buses
    from hybrid_drake.hardware.virtual.virtual_link import new_link_spec, open_side
    from hybrid_drake.hardware.virtual.virtual_robot import VirtualRobot
    from hybrid_drake.model.robot_model import RobotModel

    cfg = load_hardware_config(bundled_config_path())
    robot = RobotModel.load(cfg.robot)
    if link == "udp_multicast":
        spec = new_link_spec(cfg.virtual, list(cfg.buses))
        host = open_side(spec, "host")
        vr = VirtualRobot(cfg, robot, "", buses=open_side(spec, "robot"), imu=SimulatedImu())
    else:
        prefix = new_virtual_prefix()
        vr = VirtualRobot(cfg, robot, prefix)
        host = open_buses(cfg, prefix)
    drives = Drives(cfg)
    period = 1.0 / cfg.loop_rate_hz

    def receive() -> int:  # as RobotHardware._receive
        batches = [(name, recv_batch(bus)) for name, bus in host.items()]
        drives.decode_all(batches)
        return sum(len(frames) for _, frames in batches)

    try:
        send_frames(host, drives.enter_frames(np.full(16, 0.5)))
        vr.advance_by(2 * period)
        time.sleep(0.01)
        receive()
        q0, z = vr.joint_positions(), np.zeros(16)
        kp, kd = np.where(drives.is_wheel, 0.0, 20.0), np.full(16, 0.5)
        host_cpu = robot_cpu = 0.0
        received, ticks, t0 = 0, int(seconds / period), vr.time
        for _ in range(ticks):
            c0 = time.thread_time()
            send_frames(host, drives.command_frames(q0, z, z, kp, kd)[0])
            c1 = time.thread_time()
            vr.advance_by(period)
            c2 = time.thread_time()
            if link == "udp_multicast":
                time.sleep(2e-4)  # the replies' datagrams reach the host's sockets
            c3 = time.thread_time()
            received += receive()
            host_cpu += (c1 - c0) + (time.thread_time() - c3)
            robot_cpu += c2 - c1
        return {"link": link, "ticks": ticks, "host_can_io_ms_per_tick": round(1e3 * host_cpu / ticks, 4),
                "frames_received_per_tick": round(received / ticks, 2),
                "robot_cpu_s_per_robot_s": round(robot_cpu / (vr.time - t0), 4),
                "robot_replies": vr.summary()["replies"], "load_1min": os.getloadavg()[0]}
    finally:
        close_buses(host)
        vr.close()


def mpc_thread_interference(seconds: float = 2.0) -> dict:
    """How much a busy loop on the main thread slows down while a thread solves MPC problems
    back to back: the loop's iterations per second alone and beside the solving thread, and the
    solver's solves per second alone and beside the loop. A solver that released the GIL would
    leave the main thread's rate near its own (on a free core)."""
    import numpy as np

    from hybrid_drake.config.locomotion_config import MpcConfig
    from hybrid_drake.control.mpc import MpcSolver
    from hybrid_drake.model.robot_model import RobotModel

    robot = RobotModel.load("wheeled_mini_cheetah")
    cfg = MpcConfig()
    solver = MpcSolver(robot, cfg)
    n = cfg.horizon_steps
    x_ref = np.zeros((n, 12))
    x_ref[:, 5] = robot.params.default_height
    p_ref = np.repeat((robot.default_stance(robot.params.default_height) + robot.leg_geometry.hip_offsets)[None],
                      n, axis=0)
    x0 = np.concatenate([np.zeros(5), [robot.params.default_height], np.zeros(6), [-GRAVITY]])
    s_ref = np.ones((n, 4))

    def spin(stop: threading.Event) -> float:
        k, t0 = 0, time.perf_counter()
        a = np.ones(12)
        while not stop.is_set():
            a = a * 1.0000001  # numpy work, as the loop's blocks do
            k += 1
        return k / (time.perf_counter() - t0)

    def solve_for(stop: threading.Event, out: list) -> None:
        k, t0 = 0, time.perf_counter()
        while not stop.is_set():
            solver.solve(x0, x_ref, p_ref, s_ref, 0.03)
            k += 1
        out.append(k / (time.perf_counter() - t0))

    def timed(fn, *args):
        stop = threading.Event()
        timer = threading.Timer(seconds, stop.set)
        timer.start()
        return fn(stop, *args)

    alone = timed(spin)
    solves_alone: list = []
    timed(solve_for, solves_alone)
    stop = threading.Event()
    solves_beside: list = []
    th = threading.Thread(target=solve_for, args=(stop, solves_beside))
    th.start()
    threading.Timer(seconds, stop.set).start()
    beside = spin(stop)
    th.join()
    return {"loop_iter_per_s_alone": alone, "loop_iter_per_s_beside_mpc_thread": beside,
            "loop_slowdown": alone / beside, "solves_per_s_alone": solves_alone[0],
            "solves_per_s_beside_loop": solves_beside[0], "load_1min": os.getloadavg()[0]}


def main() -> None:
    import argparse
    import json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--budget", action="store_true", help="one timing-budget row (see run_timing_budget)")
    p.add_argument("--gil", action="store_true", help="mpc_thread_interference")
    p.add_argument("--links", default=None, help="run_link_benchmark over udp_multicast or virtual")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--bus", default="virtual")
    p.add_argument("--commands", default=None)
    p.add_argument("--neighbour", action="store_true")
    p.add_argument("--mpc", default=None)
    p.add_argument("--config", default=None, help="hardware config (default: the bundled one)")
    a = p.parse_args()
    if a.gil:
        print(json.dumps(mpc_thread_interference(a.seconds)))
    elif a.links:
        print(json.dumps(run_link_benchmark(a.seconds, a.links)))
    elif a.budget:
        print(json.dumps(run_timing_budget(a.seconds, a.bus, a.commands, a.neighbour, a.mpc, a.config)))
    else:
        print(json.dumps(run_loop_benchmark(), indent=2))


if __name__ == "__main__":
    main()
