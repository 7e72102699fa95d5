"""Mini Cheetah leg motor controller CAN protocol (bgkatz/motorcontrol firmware).

Command frame (host -> motor, arbitration id = motor id), 8 bytes, big-endian bit packing:

    [p>>8, p&FF, v>>4, (v&F)<<4 | kp>>8, kp&FF, kd>>4, (kd&F)<<4 | t>>8, t&FF]

with p 16 bits, v, kp, kd and t 12 bits each. Reply frame (motor -> host, arbitration id =
the host's id, 0 by default), 6 bytes: [id, p>>8, p&FF, v>>4, (v&F)<<4 | i>>8, i&FF].
Each field is scaled linearly onto its range: uint = (x - min) * (2^bits - 1) / (max - min),
truncated like the firmware's float-to-int cast. Ranges are per-motor configuration.

Special frames: seven 0xFF then 0xFC (enter motor mode), 0xFD (exit), 0xFE (set zero).
The controller replies to every frame it receives, special frames included.

Out-of-range values are clamped to the range and the number of clamped fields is
returned, so the caller can count them; a non-finite value raises ValueError (no frame
carries it); malformed frames raise `MalformedFrame`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from hybrid_drake.hardware.protocols.errors import MalformedFrame

ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
SET_ZERO = bytes([0xFF] * 7 + [0xFE])
_SPECIAL = {ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, SET_ZERO}

COMMAND_LENGTH = 8
REPLY_LENGTH = 6

__all__ = [
    "MalformedFrame", "FrameKind", "MotorRanges", "MotorCommand", "MotorReply", "pack_command", "unpack_command",
    "pack_reply", "unpack_reply", "classify_command", "ENTER_MOTOR_MODE", "EXIT_MOTOR_MODE", "SET_ZERO",
]


class FrameKind(Enum):
    COMMAND = "command"
    ENTER_MOTOR_MODE = "enter_motor_mode"
    EXIT_MOTOR_MODE = "exit_motor_mode"
    SET_ZERO = "set_zero"


@dataclass(frozen=True)
class MotorRanges:
    """Value ranges of one motor controller's fields (firmware defaults)."""

    p_min: float = -12.5  # rad
    p_max: float = 12.5
    v_min: float = -65.0  # rad/s
    v_max: float = 65.0
    kp_min: float = 0.0  # N m / rad
    kp_max: float = 500.0
    kd_min: float = 0.0  # N m s / rad
    kd_max: float = 5.0
    t_min: float = -18.0  # N m
    t_max: float = 18.0


@dataclass(frozen=True)
class MotorCommand:
    """Desired state and gains for one motor, in the motor's own units (rotor side of any belt)."""

    position: float
    velocity: float
    kp: float
    kd: float
    torque_ff: float


@dataclass(frozen=True)
class MotorReply:
    motor_id: int
    position: float
    velocity: float
    torque: float


def _clamp(x: float, lo: float, hi: float) -> tuple[float, int]:
    if not math.isfinite(x):  # NaN has no safe value (its clamp would be a range edge)
        raise ValueError(f"non-finite field {x}")
    if x < lo:
        return lo, 1
    if x > hi:
        return hi, 1
    return x, 0


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """Firmware scaling (math_ops.c): x already within [lo, hi]; truncates toward zero."""
    return int((x - lo) * ((1 << bits) - 1) / (hi - lo))


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return u * (hi - lo) / ((1 << bits) - 1) + lo


def pack_command(cmd: MotorCommand, r: MotorRanges) -> tuple[bytes, int]:
    """8-byte command frame and the number of fields that had to be clamped into range."""
    p, c0 = _clamp(cmd.position, r.p_min, r.p_max)
    v, c1 = _clamp(cmd.velocity, r.v_min, r.v_max)
    kp, c2 = _clamp(cmd.kp, r.kp_min, r.kp_max)
    kd, c3 = _clamp(cmd.kd, r.kd_min, r.kd_max)
    t, c4 = _clamp(cmd.torque_ff, r.t_min, r.t_max)
    pi = float_to_uint(p, r.p_min, r.p_max, 16)
    vi = float_to_uint(v, r.v_min, r.v_max, 12)
    kpi = float_to_uint(kp, r.kp_min, r.kp_max, 12)
    kdi = float_to_uint(kd, r.kd_min, r.kd_max, 12)
    ti = float_to_uint(t, r.t_min, r.t_max, 12)
    data = _pack_fields(pi, vi, kpi, kdi, ti)
    clamped = c0 + c1 + c2 + c3 + c4
    if data in _SPECIAL:
        # All fields at their maximum would read as a mode-change frame: back the torque
        # off below the special values (0xFFC..0xFFE).
        data = _pack_fields(pi, vi, kpi, kdi, 0xFFB)
        clamped += 1
    return data, clamped


def _pack_fields(pi: int, vi: int, kpi: int, kdi: int, ti: int) -> bytes:
    return bytes([
        pi >> 8, pi & 0xFF,
        vi >> 4, ((vi & 0xF) << 4) | (kpi >> 8), kpi & 0xFF,
        kdi >> 4, ((kdi & 0xF) << 4) | (ti >> 8), ti & 0xFF,
    ])


def classify_command(data: bytes) -> FrameKind:
    """What a host -> motor frame asks for; raises MalformedFrame on a wrong length."""
    data = bytes(data)
    if len(data) != COMMAND_LENGTH:
        raise MalformedFrame(f"command frame has {len(data)} bytes, expected {COMMAND_LENGTH}")
    if data == ENTER_MOTOR_MODE:
        return FrameKind.ENTER_MOTOR_MODE
    if data == EXIT_MOTOR_MODE:
        return FrameKind.EXIT_MOTOR_MODE
    if data == SET_ZERO:
        return FrameKind.SET_ZERO
    return FrameKind.COMMAND


def unpack_command(data: bytes, r: MotorRanges) -> MotorCommand:
    """Decodes a command frame (what the motor controller does on receipt)."""
    if classify_command(data) is not FrameKind.COMMAND:
        raise MalformedFrame("special frame, not a command")
    d = bytes(data)
    pi = (d[0] << 8) | d[1]
    vi = (d[2] << 4) | (d[3] >> 4)
    kpi = ((d[3] & 0xF) << 8) | d[4]
    kdi = (d[5] << 4) | (d[6] >> 4)
    ti = ((d[6] & 0xF) << 8) | d[7]
    return MotorCommand(
        uint_to_float(pi, r.p_min, r.p_max, 16),
        uint_to_float(vi, r.v_min, r.v_max, 12),
        uint_to_float(kpi, r.kp_min, r.kp_max, 12),
        uint_to_float(kdi, r.kd_min, r.kd_max, 12),
        uint_to_float(ti, r.t_min, r.t_max, 12),
    )


def pack_reply(reply: MotorReply, r: MotorRanges) -> tuple[bytes, int]:
    """6-byte reply frame (motor side) and the number of clamped fields."""
    if not 0 <= reply.motor_id <= 0xFF:
        raise ValueError(f"motor id {reply.motor_id} does not fit a byte")
    p, c0 = _clamp(reply.position, r.p_min, r.p_max)
    v, c1 = _clamp(reply.velocity, r.v_min, r.v_max)
    t, c2 = _clamp(reply.torque, r.t_min, r.t_max)
    pi = float_to_uint(p, r.p_min, r.p_max, 16)
    vi = float_to_uint(v, r.v_min, r.v_max, 12)
    ti = float_to_uint(t, r.t_min, r.t_max, 12)
    data = bytes([reply.motor_id, pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (ti >> 8), ti & 0xFF])
    return data, c0 + c1 + c2


def unpack_reply(data: bytes, r: MotorRanges) -> MotorReply:
    """Decodes a reply frame; raises MalformedFrame on a wrong length."""
    d = bytes(data)
    if len(d) != REPLY_LENGTH:
        raise MalformedFrame(f"reply frame has {len(d)} bytes, expected {REPLY_LENGTH}")
    pi = (d[1] << 8) | d[2]
    vi = (d[3] << 4) | (d[4] >> 4)
    ti = ((d[4] & 0xF) << 8) | d[5]
    return MotorReply(
        d[0],
        uint_to_float(pi, r.p_min, r.p_max, 16),
        uint_to_float(vi, r.v_min, r.v_max, 12),
        uint_to_float(ti, r.t_min, r.t_max, 12),
    )


def resolution(r: MotorRanges) -> MotorCommand:
    """One LSB of every command field: the round-trip tolerance."""
    return MotorCommand(
        (r.p_max - r.p_min) / 0xFFFF,
        (r.v_max - r.v_min) / 0xFFF,
        (r.kp_max - r.kp_min) / 0xFFF,
        (r.kd_max - r.kd_min) / 0xFFF,
        (r.t_max - r.t_min) / 0xFFF,
    )
