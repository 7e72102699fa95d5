"""ODrive CANSimple protocol for the wheel drives, with the bit work done by cantools.

The message layouts are data: `odrive_cansimple.dbc` (beside this file) defines every
message for node 0; a frame of node n has id `n << 5 | cmd_id`. Units are the ODrive's
own: turns, turns/s and N m at the motor; the conversion to the wheel joint (radians,
direction, gear ratio) is the caller's (see `config.JointConfig`).

Out-of-range velocities and torques are clamped to the axis limits and counted; a
non-finite one raises ValueError (no frame carries it); malformed frames (unknown
command, wrong length, garbage) raise `MalformedFrame`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from functools import lru_cache
from importlib import resources
from typing import Any

import cantools
import numpy as np

from hybrid_drake.hardware.protocols.errors import MalformedFrame

NODE_SHIFT = 5
CMD_MASK = 0x1F
MAX_NODE_ID = 0x3F


class Cmd(IntEnum):
    HEARTBEAT = 0x001
    ESTOP = 0x002
    SET_AXIS_STATE = 0x007
    GET_ENCODER_ESTIMATES = 0x009
    SET_CONTROLLER_MODE = 0x00B
    SET_INPUT_VEL = 0x00D
    SET_INPUT_TORQUE = 0x00E
    CLEAR_ERRORS = 0x018
    SET_VEL_GAINS = 0x01B


class AxisState(IntEnum):
    UNDEFINED = 0
    IDLE = 1
    CLOSED_LOOP_CONTROL = 8


class ControlMode(IntEnum):
    VOLTAGE = 0
    TORQUE = 1
    VELOCITY = 2
    POSITION = 3


class InputMode(IntEnum):
    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2


@dataclass(frozen=True)
class AxisLimits:
    """What a command to one axis may carry (motor side)."""

    vel_limit: float  # turns/s
    torque_limit: float  # N m


@dataclass(frozen=True)
class OdriveFrame:
    """A decoded frame: which node, which command, its signals (raw numbers, no value names)."""

    node_id: int
    cmd: Cmd
    signals: dict[str, float]
    remote: bool = False


@lru_cache(maxsize=1)
def database() -> cantools.database.can.Database:
    path = resources.files("hybrid_drake.hardware.protocols") / "odrive_cansimple.dbc"
    return cantools.database.load_string(path.read_text(), database_format="dbc")


class SignalTable:
    """One message's signal layout, read once from the DBC through cantools' API, for the compiled
    codec of the 500 Hz path (frame_kernels.le_pack / le_unpack): rows (start bit, length, signed,
    float, scale, offset) in the DBC's signal order."""

    def __init__(self, cmd: Cmd):
        msg = database().get_message_by_frame_id(int(cmd))
        for s in msg.signals:
            if s.byte_order != "little_endian" or s.length > 32 or (s.is_float and s.length != 32):
                raise ValueError(f"{msg.name}.{s.name}: the compiled codec handles little-endian signals of "
                                 f"at most 32 bits (floats of 32) only")
        self.cmd, self.length = cmd, msg.length
        self.index = {s.name: k for k, s in enumerate(msg.signals)}
        self.table = np.array([[s.start, s.length, float(s.is_signed), float(s.is_float), s.scale, s.offset]
                               for s in msg.signals], dtype=float).reshape(-1, 6)


def arbitration_id(node_id: int, cmd: Cmd) -> int:
    if not 0 <= node_id <= MAX_NODE_ID:
        raise ValueError(f"ODrive node id {node_id} outside 0..{MAX_NODE_ID}")
    return (node_id << NODE_SHIFT) | int(cmd)


def split_id(arb_id: int) -> tuple[int, int]:
    """(node_id, cmd_id) of an 11-bit frame id."""
    return arb_id >> NODE_SHIFT, arb_id & CMD_MASK


def encode(node_id: int, cmd: Cmd, **signals: float) -> tuple[int, bytes]:
    """(arbitration id, data) of one message; signal names as in the DBC."""
    msg = database().get_message_by_frame_id(int(cmd))
    return arbitration_id(node_id, cmd), bytes(msg.encode(signals, strict=True))


def decode(arb_id: int, data: bytes, remote: bool = False) -> OdriveFrame:
    """Decodes one frame; unknown commands, wrong lengths and non-finite floats are rejected."""
    if not 0 <= arb_id <= 0x7FF:
        raise MalformedFrame(f"id 0x{arb_id:X} is not an 11-bit id")
    node_id, cmd_id = split_id(arb_id)
    try:
        cmd = Cmd(cmd_id)
    except ValueError:
        raise MalformedFrame(f"unknown ODrive command 0x{cmd_id:02X} (node {node_id})") from None
    msg = database().get_message_by_frame_id(int(cmd))
    if remote:
        return OdriveFrame(node_id, cmd, {}, remote=True)
    data = bytes(data)
    if len(data) != msg.length:
        raise MalformedFrame(f"{msg.name} has {len(data)} bytes, expected {msg.length}")
    try:
        signals: dict[str, Any] = dict(msg.decode(data, decode_choices=False, scaling=True)) if msg.length else {}
    except Exception as err:  # cantools raises several types on bad content
        raise MalformedFrame(f"{msg.name}: {err}") from None
    for name, value in signals.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise MalformedFrame(f"{msg.name}.{name} is {value}")
    return OdriveFrame(node_id, cmd, {k: float(v) for k, v in signals.items()})


def _clamp(x: float, limit: float) -> tuple[float, int]:
    if not math.isfinite(x):  # no safe value for NaN: the caller damps instead
        raise ValueError(f"non-finite set-point {x}")
    if x > limit:
        return limit, 1
    if x < -limit:
        return -limit, 1
    return x, 0


def set_input_vel(node_id: int, vel: float, torque_ff: float, lim: AxisLimits) -> tuple[int, bytes, int]:
    """Velocity set-point (turns/s) with torque feed-forward (N m); returns (id, data, n_clamped)."""
    v, c0 = _clamp(vel, lim.vel_limit)
    t, c1 = _clamp(torque_ff, lim.torque_limit)
    arb, data = encode(node_id, Cmd.SET_INPUT_VEL, Input_Vel=v, Input_Torque_FF=t)
    return arb, data, c0 + c1


def set_input_torque(node_id: int, torque: float, lim: AxisLimits) -> tuple[int, bytes, int]:
    t, c = _clamp(torque, lim.torque_limit)
    arb, data = encode(node_id, Cmd.SET_INPUT_TORQUE, Input_Torque=t)
    return arb, data, c


def set_axis_state(node_id: int, state: AxisState) -> tuple[int, bytes]:
    return encode(node_id, Cmd.SET_AXIS_STATE, Axis_Requested_State=int(state))


def set_controller_mode(node_id: int, control: ControlMode, inp: InputMode) -> tuple[int, bytes]:
    return encode(node_id, Cmd.SET_CONTROLLER_MODE, Control_Mode=int(control), Input_Mode=int(inp))


def set_vel_gains(node_id: int, vel_gain: float, vel_integrator_gain: float) -> tuple[int, bytes]:
    """Velocity loop gains, N m / (turn/s) and N m / turn."""
    if not (math.isfinite(vel_gain) and math.isfinite(vel_integrator_gain)):
        raise ValueError(f"non-finite velocity gains {vel_gain}, {vel_integrator_gain}")
    return encode(node_id, Cmd.SET_VEL_GAINS, Vel_Gain=vel_gain, Vel_Integrator_Gain=vel_integrator_gain)


def estop(node_id: int) -> tuple[int, bytes]:
    return encode(node_id, Cmd.ESTOP)


def clear_errors(node_id: int) -> tuple[int, bytes]:
    return encode(node_id, Cmd.CLEAR_ERRORS)


def heartbeat(node_id: int, axis_error: int, axis_state: AxisState) -> tuple[int, bytes]:
    """ODrive side (for the emulated drives)."""
    return encode(node_id, Cmd.HEARTBEAT, Axis_Error=axis_error, Axis_State=int(axis_state),
                  Procedure_Result=0, Trajectory_Done_Flag=0)


def encoder_estimates(node_id: int, pos: float, vel: float) -> tuple[int, bytes]:
    """ODrive side: position (turns) and velocity (turns/s)."""
    return encode(node_id, Cmd.GET_ENCODER_ESTIMATES, Pos_Estimate=pos, Vel_Estimate=vel)
