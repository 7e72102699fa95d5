"""The hardware run's real-time loop (`run_loop`) and what it runs on: the run's parts (`Session`),
the station that `hardware.build_hardware_diagram` builds, the handle an `on_tick` hook gets, the
loop's result.

The loop runs the station's diagram under Drake's Simulator from a successful start-up until the
first way out (the end of the run, a fault's damping done, a signal, an exception); the monitor
paces it on RobotHardware's schedule and gives garbage collection its slot outside the tick.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, EventStatus
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.exit_codes import EXIT_FAULT, EXIT_SIGNAL_BASE
from hybrid_drake.control.mpc_async import MpcAsync
from hybrid_drake.diagrams.controller import ControllerParts
from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.protocols.imu import ImuDriver
from hybrid_drake.hardware.robot.fault_injection import CONTROLLER_FAULTS, apply_robot_faults
from hybrid_drake.hardware.robot.robot_hardware import RobotHardware
from hybrid_drake.hardware.robot.safety import JointLimits, Mode
from hybrid_drake.hardware.robot.session import GcSlot, LoopClock, sleep_pump, sleep_until
from hybrid_drake.hardware.robot.stop import StopReason, StopSignals, exception_reason
from hybrid_drake.hardware.timing.loop_timing import loop_timing
from hybrid_drake.model.robot_model import RobotModel


@dataclass
class HardwareStation:
    diagram: Diagram
    hardware: RobotHardware
    controller: ControllerParts
    estop_button: ConstantVectorSource  # 1.0 = pressed (a joystick button on the robot)
    mpc_async: MpcAsync | None = None  # the MPC beside the loop (controller.mpc_execution not sync)

    def close(self) -> None:
        if self.mpc_async is not None:
            self.mpc_async.worker.close()


@dataclass
class RunHandle:
    """What a run's `on_tick(t, run)` hook may look at or touch (tests, teleop)."""

    station: HardwareStation
    context: Context
    vrobot: object | None  # VirtualRobot on the virtual bus

    def press_estop(self) -> None:
        button = self.station.estop_button
        button.get_mutable_source_value(button.GetMyMutableContextFromRoot(self.context)).SetAtIndex(0, 1.0)


OnTick = Callable[[float, RunHandle], None]


@dataclass
class Session:
    """One hardware run's parts (`hardware.run_session` fills in the buses, IMU and robot it opens)."""

    cfg: HardwareConfig
    robot: RobotModel
    limits: JointLimits
    duration: float | None  # s of loop time; None: until stopped
    on_tick: OnTick | None
    stop: StopSignals
    buses: dict = field(default_factory=dict)  # name -> can.BusABC
    imu: ImuDriver | None = None
    vrobot: object | None = None  # VirtualRobot (lock-step) or VirtualRobotProcess; None on the robot
    pump: Callable[[float], None] = sleep_pump  # lets dt of robot time pass (start-up, shutdown)
    clock: LoopClock | None = None  # lock-step: the loop clock that leaves out the simulated robot


@dataclass
class LoopResult:
    summary: dict
    timing: dict
    faults: list[dict]
    frames: list[int]  # sent, received, malformed
    reason: StopReason
    mode: Mode
    estop: bool
    q_last: np.ndarray


def run_loop(s: Session, station: HardwareStation, start) -> LoopResult:
    """The real-time loop, from a successful start-up until the first way out: the end of the
    run, a fault's damping done (mode OFF), a signal, or an exception in any block."""
    cfg, vrobot, clock, duration, on_tick, stop = s.cfg, s.vrobot, s.clock, s.duration, s.on_tick, s.stop
    hw = station.hardware
    simulator = Simulator(station.diagram)
    context = simulator.get_mutable_context()
    hw_context = hw.GetMyMutableContextFromRoot(context)
    hw.set_initial_state(hw_context, start.readings, start.imu, 0.0)
    lockstep = clock is not None  # the simulated robot is advanced by this loop, on the loop clock
    offset = vrobot.time if lockstep else 0.0
    handle = RunHandle(station, context, vrobot)
    injected = np.zeros(len(cfg.faults), bool)
    gc_slot = GcSlot(1.0 / cfg.loop_rate_hz, hw.chain_end_s) if hw.chain_end_s else None

    # The monitor runs after every simulator step (~9 a tick, at the controller's stages): only
    # what must be looked at each step, with everything it needs bound once here.
    robot_faults = vrobot is not None and any(f.kind not in CONTROLLER_FAULTS for f in cfg.faults)
    paced = cfg.realtime_rate > 0.0
    pace_until = clock.pace_until if lockstep else sleep_until
    rate, status_of, advance = cfg.realtime_rate, hw.status, getattr(vrobot, "advance_to", None)
    run_excluded = clock.run_excluded if lockstep else None
    succeeded, off = EventStatus.Succeeded(), Mode.OFF

    def monitor(ctx):
        t = ctx.get_time()
        if gc_slot is not None:
            gc_slot.maybe_collect(t)
        if robot_faults:
            apply_robot_faults(cfg.faults, injected, t, vrobot, hw.buses)
        if lockstep:
            run_excluded(advance, t + offset)
        st = status_of(hw_context)  # mode OFF is only ever set by a tick, never by on_tick
        if paced and st.wall_start is not None:  # the loop's schedule (RobotHardware drops missed slots)
            pace_until(st.wall_start + (t - st.t_start) / rate)
        if on_tick is not None:
            on_tick(t, handle)
        if stop.requested is not None or st.mode is off:
            return EventStatus.ReachedTermination(hw, "stop")
        return succeeded

    simulator.set_monitor(monitor)
    # The monitor paces the loop, not Drake: after a late tick Drake would run the missed periods
    # back to back to catch up, where a timer-driven loop drops them (RobotHardware moves the
    # schedule on). In lock-step it paces on the loop clock that leaves out the simulated robot's
    # computation (LoopClock); otherwise on perf_counter, RobotHardware's clock.
    simulator.set_target_realtime_rate(0.0)
    error: StopReason | None = None
    # Everything built so far is long-lived: keep the cyclic GC from walking it every few
    # ticks (those walks were the loop's worst stalls, up to 5 ms); collections only in GcSlot's.
    gc.collect()
    gc.freeze()
    if gc_slot is not None:
        gc.disable()
    try:
        simulator.Initialize()
        end = math.inf if duration is None else duration
        while context.get_time() < end and stop.requested is None and hw.status(hw_context).mode is not Mode.OFF:
            simulator.AdvanceTo(min(end, context.get_time() + 1.0))
    except BaseException as err:  # noqa: BLE001 (every way out goes through the shutdown)
        error = exception_reason(err, context.get_time())
    finally:
        gc.enable()
        gc.unfreeze()
    t = context.get_time()
    st = hw.status(hw_context)
    faults = [f.as_dict() for f in st.faults]
    if error is not None:
        reason = error
        faults.append(error.fault())
    elif st.faults:
        first = st.faults[0]
        reason = StopReason("fault", f"{first.block} at t={first.t:.3f} s: {first.cause}", EXIT_FAULT)
    elif stop.requested is not None:
        reason = StopReason("signal", f"{stop.requested} at t={t:.3f} s", EXIT_SIGNAL_BASE + stop.signum,
                            "RobotHardware", stop.requested, t)
        faults.append(reason.fault())
    else:
        reason = StopReason("end", f"end of the run at t={t:.3f} s", 0)
    c = hw.counters(hw_context)
    q_last = np.zeros(16)
    q_last[~hw.drives.is_wheel] = hw.measured_leg_positions(hw_context)
    summary = {"duration_s": t, "ticks": int(c["ticks"]),
               "limit_clamps": int(c["limit_clamps"]), "protocol_clamps": int(c["protocol_clamps"]),
               "send_errors": int(c["send_errors"]), "imu_samples": int(c["imu_samples"]),
               "final_mode": st.mode.name, "interrupted": reason.kind in ("signal", "exception", "bus")}
    frames = [int(c["frames_sent"]), int(c["frames_received"]), int(c["malformed"])]
    if gc_slot is not None:
        summary["gc"] = gc_slot.summary()
    if station.mpc_async is not None:
        summary["mpc"] = {"execution": station.mpc_async.worker.mode,
                          **station.mpc_async.stats(station.mpc_async.GetMyContextFromRoot(context))}
    return LoopResult(summary, loop_timing(hw, hw_context), faults, frames, reason, st.mode, st.estop, q_last)
