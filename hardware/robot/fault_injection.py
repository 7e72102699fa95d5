"""Faults injected on purpose, named in the hardware config's `faults:` list (virtual bus only).

Each entry is one fault at one loop time, so each fault of the failsafe tests is a one-line
run. Controller-side faults (a non-finite command, an exception in a 500 Hz block) come from
`CommandFaults`, a pass-through block between the controller and RobotHardware that exists
only when such a fault is listed; robot-side faults (a silent drive or IMU, garbage frames)
act on the virtual robot, bus faults (a bus-off controller, a host gone as after SIGKILL)
on the host's buses (`apply_robot_faults`, called by the run's monitor every tick).
"""

from __future__ import annotations

import math

import can
import numpy as np
from pydrake.systems.framework import Context, EventStatus, LeafSystem

from hybrid_drake.hardware.config import InjectedFault
from hybrid_drake.model.robot_interface import ROBOT_INPUTS

CONTROLLER_FAULTS = ("nan_command", "inf_command", "block_exception")
GARBAGE = ((0x000, b"\x01\x02\x03"), (0x7F0, bytes(8)), (0x089, b"\x00\x01"))


class InjectedError(RuntimeError):
    """The exception a `block_exception` fault raises (a stand-in for a solver's or a bug's)."""


class CommandFaults(LeafSystem):
    """Passes the controller's command through; from each fault's time on, spoils it.

    Input and output ports: joint_desired_state (32), joint_feedforward_torque (16).
    nan_command / inf_command: that joint's desired position (or, for a wheel, velocity)
    becomes NaN / +inf. block_exception: this block's own periodic event raises at its time.
    Stateless: the output is a function of the input and the time.
    """

    def __init__(self, faults: list[InjectedFault], joint_names: list[str], period: float):
        super().__init__()
        self._faults = [f for f in faults if f.kind in CONTROLLER_FAULTS]
        self._index = {n: i for i, n in enumerate(joint_names)}
        self._wheel = {i for i, n in enumerate(joint_names) if n.endswith("wheel")}
        n_d, n_ff = ROBOT_INPUTS["joint_desired_state"], ROBOT_INPUTS["joint_feedforward_torque"]
        self._d = self.DeclareVectorInputPort("joint_desired_state", n_d)
        self._ff = self.DeclareVectorInputPort("joint_feedforward_torque", n_ff)
        self.DeclareVectorOutputPort("joint_desired_state", n_d, self._calc_desired)
        self.DeclareVectorOutputPort("joint_feedforward_torque", n_ff, self._calc_ff)
        if any(f.kind == "block_exception" for f in self._faults):
            self.DeclarePeriodicPublishEvent(period, 0.0, self._raise)

    def _calc_desired(self, context: Context, out) -> None:
        x = self._d.Eval(context).copy()
        t = context.get_time()
        for f in self._faults:
            if f.kind != "block_exception" and t >= f.t - 1e-9:
                i = self._index[f.joint]
                x[i + 16 if i in self._wheel else i] = math.nan if f.kind == "nan_command" else math.inf
        out.SetFromVector(x)

    def _calc_ff(self, context: Context, out) -> None:
        out.SetFromVector(self._ff.Eval(context))

    def _raise(self, context: Context) -> EventStatus:
        t = context.get_time()
        for f in self._faults:
            if f.kind == "block_exception" and t >= f.t - 1e-9:
                raise InjectedError(f"injected at t={f.t} s")
        return EventStatus.Succeeded()


class BusOff:
    """A host bus whose controller went bus-off: every read raises, sends still go out."""

    def __init__(self, bus: can.BusABC):
        self._bus = bus

    def recv(self, timeout: float | None = None) -> can.Message | None:
        raise can.CanOperationError("bus-off (injected)")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._bus.send(msg, timeout)

    def shutdown(self) -> None:
        self._bus.shutdown()


class HostGone(BusOff):
    """What the drives see of a host killed with SIGKILL (or a cut cable): nothing, ever again."""

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass


def apply_robot_faults(faults: list[InjectedFault], done: np.ndarray, t: float, vrobot, host_buses: dict) -> None:
    """Robot-side and bus faults due by loop time `t` (each once; `done` marks those applied).
    `host_buses` is the host's own dict of buses: bus_off and host_gone replace entries in it."""
    for k, f in enumerate(faults):
        if done[k] or f.kind in CONTROLLER_FAULTS or t < f.t - 1e-9:
            continue
        done[k] = True
        if f.kind == "bus_off":
            host_buses[f.bus] = BusOff(host_buses[f.bus])
        elif f.kind == "host_gone":
            for name in list(host_buses):
                host_buses[name] = HostGone(host_buses[name])
        elif f.kind == "silent":
            vrobot.silence(f.joint)
        elif f.kind == "garbage":
            vrobot.send_garbage(f.bus, list(GARBAGE))
