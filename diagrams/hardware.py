"""The hardware diagram: the controller diagram, unchanged, on RobotHardware instead of the plant.

`build_hardware_diagram` wires RobotHardware's ports to the controller's (the same names
as the simulated robot's, robot_interface.py). `run_session` is the whole run: open the
buses (real, or virtual with a simulated robot behind them), start-up, the real-time
loop (hardware_loop.py), shutdown, and a summary. The CLI's checks, printing and exit codes are
app/hardware_run.py's.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Literal

import can
import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.exit_codes import EXIT_FAULT, EXIT_SIGNAL_BASE
from hybrid_drake.control.mpc_async import MpcAsync
from hybrid_drake.control.mpc_worker import MpcWorker
from hybrid_drake.diagrams.controller import build_controller
from hybrid_drake.diagrams.hardware_loop import HardwareStation, OnTick, Session, run_loop
from hybrid_drake.diagrams.locomotion import STAGES
from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.protocols.imu import ImuDriver, make_imu
from hybrid_drake.hardware.robot.fault_injection import CONTROLLER_FAULTS, CommandFaults
from hybrid_drake.hardware.robot.robot_hardware import RobotHardware
from hybrid_drake.hardware.robot.safety import JointLimits, Mode
from hybrid_drake.hardware.robot.session import (
    LoopClock,
    close_buses,
    new_virtual_prefix,
    open_buses,
    send_each,
    shut_down,
    start_up,
)
from hybrid_drake.hardware.robot.stop import StopReason, StopSignals, exception_reason
from hybrid_drake.hardware.timing.realtime import mpc_worker_priority, realtime
from hybrid_drake.model.robot_interface import ROBOT_INPUTS, ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.command_source import add_command_timeline


def build_hardware_diagram(cfg: HardwareConfig, robot: RobotModel, limits: JointLimits,
                           buses: dict[str, can.BusABC], imu: ImuDriver, duration: float,
                           clock: Callable[[], float] | None = None) -> HardwareStation:
    """The controller is `cfg.controller` (the robot's controller.yaml with the config's overrides);
    the joint gains the drives are sent (`limits.kp`, `limits.kd`) must be its `gains`
    (JointLimits.from_config with them)."""
    ctrl = cfg.controller
    kp, kd = ctrl.gains.per_joint(len(robot.legs))
    if not (np.array_equal(limits.kp, kp) and np.array_equal(limits.kd, kd)):
        raise ValueError("limits carry other joint gains than the controller config's `gains`")
    builder = DiagramBuilder()
    chain_end = (STAGES["arbiter"] + 0.5) * ctrl.rates.event_stagger_s  # after the arbiter's stage
    hw = builder.AddNamedSystem("robot_hardware", RobotHardware(
        cfg, limits, buses, imu, clock or time.perf_counter, chain_end_s=chain_end or None,
        cpu_clock=getattr(clock, "cpu", time.thread_time)))
    mpc = None
    if cfg.locomotion and cfg.mpc_execution != "sync":
        # The solve beside the loop (thesis 5.5); its worker below the loop's priority, when it has one.
        worker = MpcWorker(robot.name, ctrl.mpc, cfg.mpc_execution, mpc_worker_priority(cfg.realtime.fifo_priority))
        mpc = MpcAsync(robot, ctrl.mpc, worker, ctrl.rates.mpc_hz, ctrl.rates.wbic_hz,
                       offset_s=STAGES["mpc"] * ctrl.rates.event_stagger_s)
    controller = build_controller(robot, ctrl, locomotion=cfg.locomotion, shadow=cfg.estimator.shadow, mpc=mpc)
    builder.AddSystem(controller.diagram)
    for name in ROBOT_OUTPUTS:
        builder.Connect(hw.GetOutputPort(name), controller.diagram.GetInputPort(name))
    command_source = controller.diagram
    if any(f.kind in CONTROLLER_FAULTS for f in cfg.faults):  # test runs only (virtual bus)
        command_source = builder.AddNamedSystem("command_faults", CommandFaults(
            cfg.faults, list(robot.joint_names), 1.0 / cfg.loop_rate_hz))
        for name in ROBOT_INPUTS:
            builder.Connect(controller.diagram.GetOutputPort(name), command_source.GetInputPort(name))
    for name in ROBOT_INPUTS:
        builder.Connect(command_source.GetOutputPort(name), hw.GetInputPort(name))
    builder.Connect(controller.diagram.GetOutputPort("joint_gains"), hw.GetInputPort("joint_gains"))
    user = add_command_timeline(builder, cfg.commands, duration)
    builder.Connect(user, controller.diagram.GetInputPort("user_command"))
    estop = builder.AddNamedSystem("estop_button", ConstantVectorSource([0.0]))
    builder.Connect(estop.get_output_port(), hw.GetInputPort("estop"))
    diagram = builder.Build()
    diagram.set_name("hardware")
    return HardwareStation(diagram, hw, controller, estop, mpc)



BusMode = Literal["virtual", "virtual-lockstep"]  # --bus; None: the robot's own buses


def run_session(cfg: HardwareConfig, bus: BusMode | bool | None, duration: float | None, *,
                prefix: str | None = None, on_tick: OnTick | None = None, realtime_rate: float | None = None,
                before_start: Callable[[object], None] | None = None) -> dict:
    """One run; returns the summary (frames, faults, loop timing, why it stopped, ...).
    `bus`: None (the robot), "virtual" (the robot in its own process, on the robot's clock) or
    "virtual-lockstep" (in this process, advanced tick by tick; `True` means this one). `realtime_rate`
    overrides the config's (0: as fast as possible, no deadline watchdog; lock-step only, for tests).
    The caller has checked the run is possible (app/hardware_run.py: check_run). SIGINT and SIGTERM
    stop the loop within a tick and go through the shutdown."""
    mode = "virtual-lockstep" if bus is True else bus or None
    if realtime_rate is not None:
        cfg = dataclasses.replace(cfg, realtime_rate=realtime_rate)
    robot = RobotModel.load(cfg.robot)
    s = Session(cfg, robot, JointLimits.from_config(cfg, robot, gains=cfg.controller.gains), duration,
                on_tick, StopSignals())
    try:
        with s.stop.install():
            if mode == "virtual":  # started before the loop's scheduling is asked for: not inherited
                from hybrid_drake.hardware.protocols.imu import MicrostrainMipImu
                from hybrid_drake.hardware.virtual.virtual_link import new_link_spec, open_side
                from hybrid_drake.hardware.virtual.virtual_process import VirtualRobotProcess

                spec = new_link_spec(cfg.virtual, list(cfg.buses))
                s.vrobot = VirtualRobotProcess(cfg, spec, cfg.realtime_rate)
                s.vrobot.wait_ready()
                if before_start is not None:
                    before_start(s.vrobot)
                s.imu = make_imu(cfg.imu, MicrostrainMipImu(s.vrobot.imu_stream))
                s.buses = open_side(spec, "host")
            elif mode == "virtual-lockstep":
                from hybrid_drake.hardware.virtual.virtual_robot import VirtualRobot

                prefix = prefix or new_virtual_prefix()
                s.vrobot = vrobot = VirtualRobot(cfg, robot, prefix)
                if before_start is not None:
                    before_start(vrobot)
                s.clock = clock = LoopClock()

                def pump(dt: float) -> None:
                    clock.run_excluded(vrobot.advance_by, dt)

                s.pump = pump
                s.imu = make_imu(cfg.imu, vrobot.imu)
                s.buses = open_buses(cfg, prefix)
            elif mode is None:
                s.imu = make_imu(cfg.imu, None)
                s.buses = open_buses(cfg, None)
            else:
                raise ValueError(f"bus {mode!r}: one of virtual, virtual-lockstep or None")
            # Lock-step runs the physics in this process: a real-time class would hand it to it too.
            with realtime(cfg.realtime, apply=mode != "virtual-lockstep") as got:
                summary = _run(s)
                summary["realtime"] = {**got, "gc_frozen": "loop" in summary}
                summary["bus"] = mode or "robot"
                return summary
    finally:
        close_buses(s.buses)
        if s.imu is not None:
            s.imu.close()
        if s.vrobot is not None:
            s.vrobot.close()


def _run(s: Session) -> dict:
    wall0 = time.perf_counter()
    station = build_hardware_diagram(s.cfg, s.robot, s.limits, s.buses, s.imu, s.duration or 3600.0, s.clock)
    try:
        return _run_station(station, s, wall0)
    finally:
        station.close()


def _run_station(station: HardwareStation, s: Session, wall0: float) -> dict:
    hw, cfg, limits, buses, pump, stop = station.hardware, s.cfg, s.limits, s.buses, s.pump, s.stop
    summary: dict = {}
    faults: list[dict] = []
    if stop.requested is not None:  # before any frame: nothing to undo
        reason = StopReason("signal", f"{stop.requested} before start-up", EXIT_SIGNAL_BASE + stop.signum,
                            "start-up", stop.requested)
        summary["startup"] = {"ok": False, "frames_sent": 0, "frames_received": 0}
        summary["frames"] = {"sent": 0, "received": 0, "malformed": 0}
        return _finish(summary, [reason.fault()], reason, wall0, s.vrobot)
    try:
        start = start_up(hw.drives, buses, s.imu, limits, cfg, pump)
    except BaseException as err:  # noqa: BLE001 (some drives may be in motor mode already)
        stop.in_shutdown = True
        send_each(buses, hw.drives.exit_frames())
        reason = exception_reason(err, 0.0)
        summary["startup"] = {"ok": False, "frames_sent": 0, "frames_received": 0}
        summary["frames"] = {"sent": 0, "received": 0, "malformed": 0}
        return _finish(summary, faults + [reason.fault()], reason, wall0, s.vrobot)
    summary["startup"] = {"ok": start.ok, "frames_sent": start.frames_sent, "frames_received": start.frames_received}
    faults += [f.as_dict() for f in start.faults]
    frames = [start.frames_sent, start.frames_received, start.malformed]
    if not start.ok:
        reason = StopReason("fault", f"start-up: {start.faults[0].cause}", EXIT_FAULT)
    elif stop.requested is not None:  # a signal during start-up: every drive is in motor mode
        reason = StopReason("signal", f"{stop.requested} during start-up", EXIT_SIGNAL_BASE + stop.signum,
                            "start-up", stop.requested)
        faults.append(reason.fault())
        stop.in_shutdown = True
        q = np.array([start.readings[i].position if i in start.readings else 0.0 for i in range(16)])
        end = shut_down(hw.drives, buses, limits, cfg, pump, q, stop=stop)
        faults += [f.as_dict() for f in end.faults]
        frames = [a + b for a, b in zip(frames, (end.frames_sent, end.frames_received, end.malformed), strict=True)]
    else:
        loop = run_loop(s, station, start)
        summary["loop"], summary["timing"] = loop.summary, loop.timing
        faults += loop.faults
        frames = [a + b for a, b in zip(frames, loop.frames, strict=True)]
        reason = loop.reason
        stop.in_shutdown = True
        end = shut_down(hw.drives, buses, limits, cfg, pump, loop.q_last, damp=loop.mode is not Mode.OFF,
                        stop=stop, estop=loop.estop, t0=loop.summary["duration_s"])
        faults += [f.as_dict() for f in end.faults]
        frames = [a + b for a, b in zip(frames, (end.frames_sent, end.frames_received, end.malformed), strict=True)]
    summary["frames"] = dict(zip(("sent", "received", "malformed"), frames, strict=True))
    return _finish(summary, faults, reason, wall0, s.vrobot)


def _finish(summary: dict, faults: list[dict], reason: StopReason, wall0: float, vrobot) -> dict:
    summary.update({"faults": faults, "stop": reason.as_dict(), "wall_time_s": time.perf_counter() - wall0})
    if vrobot is not None:
        summary["virtual"] = vrobot.summary()
    return summary
