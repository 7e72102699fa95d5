"""The hardware diagram: the controller diagram, unchanged, on RobotHardware instead of the plant.

`build_hardware_diagram` wires RobotHardware's ports to the controller's (the same names
as the simulated robot's, robot_interface.py). `run_session` is the whole run: open the
buses (real, or virtual with a simulated robot behind them), start-up, the real-time
loop (hardware_loop.py), shutdown, and a summary. `run_hardware` is the CLI's entry point.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable

import can
import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.controller_config import ControllerConfig, load_controller_config
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.control.mpc_async import MpcAsync
from hybrid_drake.control.mpc_worker import MpcWorker
from hybrid_drake.diagrams.controller import build_controller
from hybrid_drake.diagrams.hardware_loop import HardwareStation, OnTick, run_loop
from hybrid_drake.diagrams.hardware_summary import format_summary
from hybrid_drake.diagrams.locomotion import STAGES
from hybrid_drake.hardware.config import HardwareConfig, with_timeline
from hybrid_drake.hardware.loading import load_hardware_config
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
    sleep_pump,
    start_up,
)
from hybrid_drake.hardware.robot.stop import EXIT_FAULT, EXIT_SIGNAL_BASE, StopReason, StopSignals, exception_reason
from hybrid_drake.hardware.timing.realtime import mpc_worker_priority, realtime
from hybrid_drake.model.robot_interface import ROBOT_INPUTS, ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.command_source import add_command_timeline


def build_hardware_diagram(cfg: HardwareConfig, robot: RobotModel, limits: JointLimits,
                           buses: dict[str, can.BusABC], imu: ImuDriver, duration: float,
                           clock: Callable[[], float] | None = None,
                           ctrl: ControllerConfig | None = None) -> HardwareStation:
    """`ctrl` defaults to the robot's controller.yaml; the joint gains the drives are sent
    (`limits.kp`, `limits.kd`) must be its `gains` (JointLimits.from_config with them)."""
    ctrl = ctrl or load_controller_config(robot.name)
    kp, kd = ctrl.gains.per_joint(len(robot.legs))
    if not (np.array_equal(limits.kp, kp) and np.array_equal(limits.kd, kd)):
        raise ValueError("limits carry other joint gains than the controller config's `gains`")
    builder = DiagramBuilder()
    chain_end = (STAGES["arbiter"] + 0.5) * ctrl.rates.event_stagger_s  # after the arbiter's stage
    hw = builder.AddNamedSystem("robot_hardware", RobotHardware(
        cfg, limits, buses, imu, clock or time.perf_counter, chain_end_s=chain_end or None,
        cpu_clock=getattr(clock, "cpu", time.thread_time)))
    c = cfg.controller
    mpc = None
    if c.locomotion and c.mpc_execution != "sync":
        # The solve beside the loop (thesis 5.5); its worker below the loop's priority, when it has one.
        worker = MpcWorker(robot.name, ctrl.mpc, c.mpc_execution, mpc_worker_priority(cfg.realtime.fifo_priority))
        mpc = MpcAsync(robot, ctrl.mpc, worker, ctrl.rates.mpc_hz, ctrl.rates.wbic_hz,
                       offset_s=STAGES["mpc"] * ctrl.rates.event_stagger_s)
    controller = build_controller(robot, ctrl, locomotion=c.locomotion, shadow=c.shadow_estimator, mpc=mpc)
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




BUS_MODES = ("virtual", "virtual-lockstep")  # --bus values; none: the robot's own buses


def bus_mode(virtual: bool | str | None) -> str | None:
    """None (the robot), "virtual" (the robot in its own process, on the robot's clock) or
    "virtual-lockstep" (in this process, advanced tick by tick; `True` means this one)."""
    if virtual is True:
        return "virtual-lockstep"
    if not virtual:
        return None
    if virtual not in BUS_MODES:
        raise ConfigError(None, "--bus", f"{virtual!r} is not allowed; allowed: {', '.join(BUS_MODES)}")
    return virtual


def run_session(cfg: HardwareConfig, virtual: bool | str | None, duration: float | None, *,
                prefix: str | None = None, on_tick: OnTick | None = None, realtime_rate: float | None = None,
                before_start: Callable[[object], None] | None = None) -> dict:
    """One run; returns the summary (frames, faults, loop timing, why it stopped, ...).
    `virtual`: see `bus_mode`. `realtime_rate` overrides the config's (0: as fast as possible,
    no deadline watchdog; lock-step only, for tests). SIGINT and SIGTERM stop the loop within a
    tick and go through the shutdown."""
    mode = bus_mode(virtual)
    if realtime_rate is not None:
        cfg = dataclasses.replace(cfg, realtime_rate=realtime_rate)
    if mode == "virtual" and cfg.realtime_rate <= 0.0:
        raise ConfigError(None, "realtime_rate", "0 (unpaced) needs --bus virtual-lockstep: the robot in its own "
                                                 "process runs on its own clock")
    stop = StopSignals()
    robot = RobotModel.load(cfg.robot)
    ctrl = load_controller_config(robot.name)
    limits = JointLimits.from_config(cfg, robot, gains=ctrl.gains)
    vrobot = None
    buses: dict = {}
    imu = None
    try:
        with stop.install():
            if mode == "virtual":  # started before the loop's scheduling is asked for: not inherited
                from hybrid_drake.hardware.protocols.imu import MicrostrainMipImu
                from hybrid_drake.hardware.virtual.virtual_link import new_link_spec, open_side
                from hybrid_drake.hardware.virtual.virtual_process import VirtualRobotProcess

                spec = new_link_spec(cfg.virtual, list(cfg.buses))
                vrobot = VirtualRobotProcess(cfg, spec, cfg.realtime_rate)
                vrobot.wait_ready()
                if before_start is not None:
                    before_start(vrobot)
                imu = make_imu(cfg.imu, MicrostrainMipImu(vrobot.imu_stream))
                buses = open_side(spec, "host")
                pump, clock = sleep_pump, None
            elif mode == "virtual-lockstep":
                from hybrid_drake.hardware.virtual.virtual_robot import VirtualRobot

                prefix = prefix or new_virtual_prefix()
                vrobot = VirtualRobot(cfg, robot, prefix)
                if before_start is not None:
                    before_start(vrobot)
                clock = LoopClock()

                def pump(dt: float) -> None:
                    clock.run_excluded(vrobot.advance_by, dt)

                imu = make_imu(cfg.imu, vrobot.imu)
                buses = open_buses(cfg, prefix)
            else:
                pump, clock = sleep_pump, None
                imu = make_imu(cfg.imu, None)
                buses = open_buses(cfg, None)
            # Lock-step runs the physics in this process: a real-time class would hand it to it too.
            with realtime(cfg.realtime, apply=mode != "virtual-lockstep") as got:
                summary = _run(cfg, robot, ctrl, limits, buses, imu, vrobot, pump, clock, duration, on_tick, stop)
                summary["realtime"] = {**got, "gc_frozen": "loop" in summary}
                summary["bus"] = mode or "robot"
                return summary
    finally:
        close_buses(buses)
        if imu is not None:
            imu.close()
        if vrobot is not None:
            vrobot.close()


def _run(cfg, robot, ctrl, limits, buses, imu, vrobot, pump, clock, duration, on_tick, stop: StopSignals) -> dict:
    wall0 = time.perf_counter()
    station = build_hardware_diagram(cfg, robot, limits, buses, imu, duration if duration else 3600.0, clock, ctrl)
    try:
        return _run_station(station, cfg, limits, buses, imu, vrobot, pump, clock, duration, on_tick, stop, wall0)
    finally:
        station.close()


def _run_station(station, cfg, limits, buses, imu, vrobot, pump, clock, duration, on_tick, stop, wall0) -> dict:
    hw = station.hardware
    summary: dict = {}
    faults: list[dict] = []
    if stop.requested is not None:  # before any frame: nothing to undo
        reason = StopReason("signal", f"{stop.requested} before start-up", EXIT_SIGNAL_BASE + stop.signum,
                            "start-up", stop.requested)
        summary["startup"] = {"ok": False, "frames_sent": 0, "frames_received": 0}
        summary["frames"] = {"sent": 0, "received": 0, "malformed": 0}
        return _finish(summary, [reason.fault()], reason, wall0, vrobot)
    try:
        start = start_up(hw.drives, buses, imu, limits, cfg, pump)
    except BaseException as err:  # noqa: BLE001 (some drives may be in motor mode already)
        stop.in_shutdown = True
        send_each(buses, hw.drives.exit_frames())
        reason = exception_reason(err, 0.0)
        summary["startup"] = {"ok": False, "frames_sent": 0, "frames_received": 0}
        summary["frames"] = {"sent": 0, "received": 0, "malformed": 0}
        return _finish(summary, faults + [reason.fault()], reason, wall0, vrobot)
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
        loop = run_loop(cfg, station, start, vrobot, clock, duration, on_tick, stop)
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
    return _finish(summary, faults, reason, wall0, vrobot)


def _finish(summary: dict, faults: list[dict], reason: StopReason, wall0: float, vrobot) -> dict:
    summary.update({"faults": faults, "stop": reason.as_dict(), "wall_time_s": time.perf_counter() - wall0})
    if vrobot is not None:
        summary["virtual"] = vrobot.summary()
    return summary


def run_hardware(config_path: str, bus: str | None, duration: float | None, commands: str | None = None) -> int:
    """`hybrid-drake hardware CONFIG.yaml [--bus virtual|virtual-lockstep] [--duration S] [--commands FILE]`.
    Exit code: 0 clean, 1 a fault (watchdog, non-finite command, deadlines, e-stop, bus error), 2 bad input,
    3 an exception in a block, 128 + n stopped by signal n (130 SIGINT, 143 SIGTERM). Every
    way out went through damping and out of motor mode; the summary's last line says why."""
    try:
        if bus is not None and bus not in BUS_MODES:
            raise ConfigError(None, "--bus", f"{bus!r} is not allowed; allowed: {', '.join(BUS_MODES)} "
                                             "(or omit for the robot)")
        if duration is not None and duration <= 0.0:
            raise ConfigError(None, "--duration", "must be > 0 s")
        cfg = load_hardware_config(config_path)
        if commands is not None:
            cfg = with_timeline(cfg, commands)
        if bus is None and cfg.imu.driver == "simulated":
            raise ConfigError(config_path, "imu.driver",
                              "'simulated' needs --bus virtual; on the robot: microstrain_mip")
        if bus is None and cfg.faults:
            raise ConfigError(config_path, "faults", "injected faults need --bus virtual; on the robot: none")
        if bus == "virtual" and cfg.realtime_rate <= 0.0:
            raise ConfigError(config_path, "realtime_rate", "0 (unpaced) needs --bus virtual-lockstep: the robot "
                                                            "in its own process runs on its own clock")
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        summary = run_session(cfg, bus, duration)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:  # the virtual robot's process did not come up
        print(f"error: {err}", file=sys.stderr)
        return 1
    except (can.CanError, OSError, ImportError) as err:
        print(f"error: cannot open the robot's CAN buses or IMU ({config_path}): {err}", file=sys.stderr)
        return 1
    print(format_summary(summary))
    code = summary["stop"]["exit_code"]
    return code if code or (not summary["faults"] and summary["startup"]["ok"]) else EXIT_FAULT
