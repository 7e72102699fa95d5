"""Start-up and shutdown sequences around the control loop, and the buses they run on.

`pump(dt)` lets time pass: a sleep on the robot, a step of the simulated robot on the
virtual bus. Both sequences only send frames made by `Drives` and limited by `JointLimits`.
"""

from __future__ import annotations

import gc
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.protocols.errors import MalformedFrame
from hybrid_drake.hardware.protocols.imu import ImuDriver, ImuSample
from hybrid_drake.hardware.robot.drives import AxisStatus, Drives, Frame, JointReading
from hybrid_drake.hardware.robot.hardware_status import send_frames
from hybrid_drake.hardware.robot.safety import Fault, JointLimits, damping_command
from hybrid_drake.hardware.robot.stop import StopSignals

Pump = Callable[[float], None]
STARTUP_RETRY = 0.05  # s between repeated "enter motor mode" to drives that have not answered


def open_buses(cfg: HardwareConfig, virtual_prefix: str | None = None) -> dict[str, can.BusABC]:
    """One python-can bus per configured bus; on the virtual bus, channels `<prefix>-<name>`."""
    buses: dict[str, can.BusABC] = {}
    try:
        for name, b in cfg.buses.items():
            if virtual_prefix is not None:
                buses[name] = can.Bus(interface="virtual", channel=f"{virtual_prefix}-{name}")
            else:
                buses[name] = can.Bus(interface=b.interface, channel=b.channel, bitrate=b.bitrate)
    except BaseException:
        close_buses(buses)
        raise
    return buses


def new_virtual_prefix() -> str:
    return f"hybrid-drake-{uuid.uuid4().hex[:8]}"


def close_buses(buses: dict[str, can.BusABC]) -> None:
    for bus in buses.values():
        bus.shutdown()


@dataclass
class SequenceResult:
    ok: bool = True
    readings: dict[int, JointReading] = field(default_factory=dict)
    imu: ImuSample | None = None
    faults: list[Fault] = field(default_factory=list)
    frames_sent: int = 0
    frames_received: int = 0
    malformed: int = 0


def _drain(drives: Drives, buses: dict[str, can.BusABC], res: SequenceResult,
           axis: dict[int, AxisStatus] | None = None) -> None:
    for name, bus in buses.items():
        while (msg := bus.recv(0.0)) is not None:
            res.frames_received += 1
            try:
                r = drives.decode(name, msg.arbitration_id, bytes(msg.data), msg.is_remote_frame)
            except MalformedFrame:
                res.malformed += 1
                continue
            if isinstance(r, JointReading):
                res.readings[r.joint] = r
            elif isinstance(r, AxisStatus) and axis is not None:
                axis[r.joint] = r


def start_up(drives: Drives, buses: dict[str, can.BusABC], imu: ImuDriver, lim: JointLimits, cfg: HardwareConfig,
             pump: Pump, t0: float = 0.0) -> SequenceResult:
    """Every drive into motor mode (wheels: velocity control, closed loop) and every drive and
    the IMU heard from within `startup_timeout`; otherwise every drive is sent out of motor
    mode again and the result lists who stayed silent."""
    res = SequenceResult()
    _drain(drives, buses, SequenceResult())  # stale frames from before we started
    sent, _ = send_frames(buses, drives.enter_frames(lim.kd))
    res.frames_sent += sent
    dt = 1.0 / cfg.loop_rate_hz
    axis: dict[int, AxisStatus] = {}
    wheels = set(np.flatnonzero(drives.is_wheel).tolist())
    elapsed, next_retry = 0.0, STARTUP_RETRY
    # Zero-velocity set-points to the wheels every tick: their axis watchdog (up to 100 ms)
    # must not expire while we wait for the heartbeat that says "closed loop".
    wheel_feed = [f for i, f in enumerate(drives.command_frames(*damping_command(lim, np.zeros(16)))[0])
                  if drives.is_wheel[i]]
    while elapsed < cfg.safety.startup_timeout:
        pump(dt)
        elapsed += dt
        _drain(drives, buses, res, axis)
        res.frames_sent += send_frames(buses, wheel_feed)[0]
        res.imu = imu.poll() or res.imu
        ready = {i for i, a in axis.items() if a.axis_state == odrive.AxisState.CLOSED_LOOP_CONTROL
                 and a.axis_error == 0}
        if len(res.readings) == len(drives.joints) and wheels <= ready and res.imu is not None:
            return res
        if elapsed >= next_retry - 1e-9:  # a lost frame or reply: ask the silent ones again
            next_retry += STARTUP_RETRY
            silent = {i for i in range(len(drives.joints)) if i not in res.readings and i not in wheels}
            silent |= {i for i in wheels if i not in res.readings or i not in ready}
            res.frames_sent += send_frames(buses, drives.enter_frames(lim.kd, silent))[0]
    names = [j.joint for j in drives.joints]
    missing = [names[i] for i in range(len(names)) if i not in res.readings]
    missing += [f"{names[i]} (not in closed loop)" for i in sorted(wheels - set(axis))
                if names[i] not in missing]
    missing += [f"{names[i]} (axis error 0x{a.axis_error:X})" for i, a in axis.items() if a.axis_error]
    missing += ["imu"] if res.imu is None else []
    res.ok = False
    res.faults.append(Fault(t0 + elapsed, "start-up", f"no answer within {cfg.safety.startup_timeout} s: "
                                                      f"{', '.join(missing)}"))
    sent, _ = send_frames(buses, drives.exit_frames())
    res.frames_sent += sent
    pump(dt)
    _drain(drives, buses, res)
    return res


def send_each(buses: dict[str, can.BusABC], frames: list[Frame]) -> int:
    """Sends every frame on its own, whatever the others do (shutdown: nothing may stop the
    exit frames). Returns how many went out."""
    sent = 0
    for bus, arb, data in frames:
        try:
            buses[bus].send(can.Message(arbitration_id=arb, data=data, is_extended_id=False), timeout=0.0)
            sent += 1
        except Exception:  # noqa: BLE001 (a dead bus must not keep the other drives in motor mode)
            pass
    return sent


def _careful(res: SequenceResult, t: float, what: str, fn: Callable[..., object], *args) -> None:
    """Runs one step of the shutdown; a failure is recorded once per kind, never raised."""
    try:
        fn(*args)
    except Exception as err:  # noqa: BLE001
        cause = f"{what} failed: {type(err).__name__}: {err}"
        if all(f.cause != cause for f in res.faults):
            res.faults.append(Fault(t, "shutdown", cause))


def shut_down(drives: Drives, buses: dict[str, can.BusABC], lim: JointLimits, cfg: HardwareConfig, pump: Pump,
              q_last: np.ndarray, damp: bool = True, stop: StopSignals | None = None, estop: bool = False,
              t0: float = 0.0) -> SequenceResult:
    """Damping for `shutdown_damping` seconds (unless the loop already did it), then every
    drive out of motor mode (with the ODrives' own Estop when `estop`, or when a second
    signal cut the damping short). Nothing that fails on the way stops the exit frames."""
    res = SequenceResult()
    dt = 1.0 / cfg.loop_rate_hz
    hurried = False
    try:
        if damp:
            frames = []
            for i in np.flatnonzero(drives.is_wheel):
                frames += drives.wheel_gain_frames(int(i), float(lim.damping_kd[i]))
            res.frames_sent += send_each(buses, frames)
            damping, _ = drives.command_frames(*damping_command(lim, q_last))
            for k in range(max(1, round(cfg.safety.shutdown_damping / dt))):
                res.frames_sent += send_each(buses, damping)
                _careful(res, t0 + k * dt, "simulated robot step", pump, dt)
                _careful(res, t0 + k * dt, "reading the buses", _drain, drives, buses, res)
                if stop is not None and stop.hurry:  # a second Ctrl-C: the drives' own stop now
                    hurried = True
                    res.faults.append(Fault(t0 + k * dt, "shutdown", "second signal during damping: e-stop"))
                    break
    except BaseException as err:  # noqa: BLE001 (whatever it is, the exit frames below go out)
        res.faults.append(Fault(t0, "shutdown", f"{type(err).__name__} during damping: {err}"))
    finally:
        res.frames_sent += send_each(buses, drives.exit_frames(estop=estop or hurried))
        _careful(res, t0, "simulated robot step", pump, dt)
        _careful(res, t0, "reading the buses", _drain, drives, buses, res)
    return res


def sleep_pump(dt: float) -> None:
    time.sleep(dt)


def sleep_until(wall: float, clock: Callable[[], float] = time.perf_counter) -> None:
    """Sleeps until `clock` reads `wall` (the loop's pacing; perf_counter: the robot's own clock)."""
    remaining = wall - clock()
    if remaining > 0.0:
        time.sleep(remaining)


class LoopClock:
    """The loop's wall clock: perf_counter minus the time spent computing the simulated robot.

    On the virtual bus the robot's physics runs inside our process; on the real robot it runs
    in parallel on its own hardware. Excluding it makes loop timing and deadlines those of the
    controller side, as they would be on the robot. On the robot nothing is excluded.
    """

    def __init__(self) -> None:
        self.excluded = 0.0
        self.excluded_cpu = 0.0

    def __call__(self) -> float:
        return time.perf_counter() - self.excluded

    def cpu(self) -> float:
        """The loop thread's CPU time without the simulated robot's."""
        return time.thread_time() - self.excluded_cpu

    def run_excluded(self, fn: Callable[..., None], *args) -> None:
        t, c = time.perf_counter(), time.thread_time()
        try:
            fn(*args)
        finally:
            self.excluded += time.perf_counter() - t
            self.excluded_cpu += time.thread_time() - c

    def pace_until(self, wall: float) -> None:
        """Sleeps until the loop clock reads `wall`."""
        sleep_until(wall, self)


class GcSlot:
    """Cyclic garbage collection outside the tick. The loop runs with the collector off (after
    `gc.freeze()` of everything built before it): a tick makes no reference cycles (measured:
    tests/test_hardware_timing.py), so an automatic collection would only walk live objects, at
    a random point of some tick. Every `every_s` of loop time the young generation is collected
    in the slot after the period's last stage, where the next tick is furthest away."""

    def __init__(self, period: float, chain_end: float, every_s: float = 1.0):
        self._period, self._chain_end, self._every = period, chain_end, every_s
        self._next = every_s
        self.collections, self.collected, self.max_ms = 0, 0, 0.0

    def maybe_collect(self, t: float) -> None:
        if t + 1e-9 < self._next or abs((t % self._period) - self._chain_end) > 1e-7:
            return
        self._next = t + self._every
        t0 = time.perf_counter()
        self.collected += gc.collect(0)
        self.max_ms = max(self.max_ms, 1e3 * (time.perf_counter() - t0))
        self.collections += 1

    def summary(self) -> dict:
        return {"collections": self.collections, "collected_objects": self.collected,
                "max_ms": round(self.max_ms, 4)}
