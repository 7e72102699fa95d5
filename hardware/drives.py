"""The robot's 16 drives as the host sees them: joint units <-> frames, per the config.

`Drives` holds only configuration (ids, directions, ratios, ranges): no mutable state,
so the LeafSystem and the start-up/shutdown procedures can share one instance.
Frames are `(bus_name, arbitration_id, data)` triples; the caller owns the buses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybrid_drake.hardware import mini_cheetah_motor as mc
from hybrid_drake.hardware import odrive
from hybrid_drake.hardware.config import HardwareConfig, JointConfig
from hybrid_drake.hardware.errors import MalformedFrame

TWO_PI = 2.0 * math.pi
Frame = tuple[str, int, bytes]


@dataclass(frozen=True)
class JointReading:
    """A drive's report in joint units."""

    joint: int  # index into the 16 joints
    position: float  # rad
    velocity: float  # rad/s
    torque: float | None  # N m (None: the ODrive encoder estimate carries none)


@dataclass(frozen=True)
class AxisStatus:
    joint: int
    axis_error: int
    axis_state: int


class Drives:
    def __init__(self, cfg: HardwareConfig, v_max: np.ndarray | None = None, tau_max: np.ndarray | None = None):
        self.cfg = cfg
        self.joints: list[JointConfig] = list(cfg.joints)
        self.ranges = [cfg.ranges_of(j) if j.driver == "mini_cheetah" else None for j in self.joints]
        self.is_wheel = np.array([j.driver == "odrive" for j in self.joints])
        self._mc_by_bus: dict[str, dict[int, int]] = {}
        self._od_by_bus: dict[str, dict[int, int]] = {}
        for i, j in enumerate(self.joints):
            table = self._mc_by_bus if j.driver == "mini_cheetah" else self._od_by_bus
            table.setdefault(j.bus, {})[j.id] = i
        v_max = np.full(16, math.inf) if v_max is None else v_max
        tau_max = np.full(16, math.inf) if tau_max is None else tau_max
        self.axis_limits = [
            odrive.AxisLimits(vel_limit=v_max[i] * j.gear_ratio / TWO_PI, torque_limit=tau_max[i] / j.gear_ratio)
            if j.driver == "odrive" else None
            for i, j in enumerate(self.joints)
        ]

    # --- joint <-> drive units -------------------------------------------------------------
    def to_motor(self, i: int, q: float, v: float, tau: float, kp: float, kd: float):
        j = self.joints[i]
        d, g = j.direction, j.gear_ratio
        return d * g * (q - j.zero_offset), d * g * v, d * tau / g, kp / g**2, kd / g**2

    def to_joint(self, i: int, p_m: float, v_m: float, t_m: float | None):
        j = self.joints[i]
        d, g = j.direction, j.gear_ratio
        return d * p_m / g + j.zero_offset, d * v_m / g, None if t_m is None else d * t_m * g

    # --- host -> drives ---------------------------------------------------------------------
    def command_frames(self, q, v, tau, kp, kd) -> tuple[list[Frame], int]:
        """One frame per drive from joint-side arrays of 16 (already limited); returns the
        frames and how many fields the protocol ranges had to clamp (0 when the config's
        limits fit the ranges, which `check_ranges` verifies)."""
        frames: list[Frame] = []
        clamped = 0
        for i, j in enumerate(self.joints):
            p_m, v_m, t_m, kp_m, kd_m = self.to_motor(i, q[i], v[i], tau[i], kp[i], kd[i])
            if j.driver == "mini_cheetah":
                data, c = mc.pack_command(mc.MotorCommand(p_m, v_m, kp_m, kd_m, t_m), self.ranges[i])
                frames.append((j.bus, j.id, data))
            else:
                arb, data, c = odrive.set_input_vel(j.id, v_m / TWO_PI, t_m, self.axis_limits[i])
                frames.append((j.bus, arb, data))
            clamped += c
        return frames, clamped

    def enter_frames(self, wheel_kd: np.ndarray, only: set[int] | None = None) -> list[Frame]:
        """Leg drives into motor mode; wheel axes to velocity control with their gains, closed loop."""
        out: list[Frame] = []
        for i, j in enumerate(self.joints):
            if only is not None and i not in only:
                continue
            if j.driver == "mini_cheetah":
                out.append((j.bus, j.id, mc.ENTER_MOTOR_MODE))
            else:
                out.extend(self.wheel_gain_frames(i, float(wheel_kd[i])))
                out.append((j.bus, *odrive.set_controller_mode(j.id, odrive.ControlMode.VELOCITY,
                                                               odrive.InputMode.PASSTHROUGH)))
                out.append((j.bus, *odrive.set_axis_state(j.id, odrive.AxisState.CLOSED_LOOP_CONTROL)))
        return out

    def wheel_gain_frames(self, i: int, kd: float) -> list[Frame]:
        j = self.joints[i]
        vel_gain = kd / j.gear_ratio**2 * TWO_PI  # N m / (turn/s) at the motor
        return [(j.bus, *odrive.set_vel_gains(j.id, vel_gain, 0.0))]

    def estop_frames(self) -> list[Frame]:
        """The ODrives' own stop (axis to idle with ESTOP_REQUESTED, latched until Clear_Errors)."""
        return [(j.bus, *odrive.estop(j.id)) for j in self.joints if j.driver == "odrive"]

    def exit_frames(self, estop: bool = False) -> list[Frame]:
        out: list[Frame] = []
        for j in self.joints:
            if j.driver == "mini_cheetah":
                out.append((j.bus, j.id, mc.EXIT_MOTOR_MODE))
            else:
                out.append((j.bus, *odrive.set_axis_state(j.id, odrive.AxisState.IDLE)))
                if estop:
                    out.append((j.bus, *odrive.estop(j.id)))
        return out

    # --- drives -> host ---------------------------------------------------------------------
    def decode(self, bus: str, arb_id: int, data: bytes, remote: bool = False) -> JointReading | AxisStatus | None:
        """A received frame in joint units; None for frames that need no action (our own
        command ids echoed by another host, RTR requests). Raises MalformedFrame."""
        mc_table = self._mc_by_bus.get(bus, {})
        if mc_table and arb_id == self.cfg.host_id and not remote:
            if len(data) < 1:
                raise MalformedFrame("empty reply")
            i = mc_table.get(data[0])
            if i is None:
                raise MalformedFrame(f"reply from unknown motor id {data[0]} on {bus}")
            r = mc.unpack_reply(data, self.ranges[i])
            q, v, t = self.to_joint(i, r.position, r.velocity, r.torque)
            return JointReading(i, q, v, t)
        node, _ = odrive.split_id(arb_id)
        od_table = self._od_by_bus.get(bus, {})
        if node in od_table:
            i = od_table[node]
            f = odrive.decode(arb_id, data, remote)
            if f.remote:
                return None
            if f.cmd is odrive.Cmd.GET_ENCODER_ESTIMATES:
                q, v, _ = self.to_joint(i, f.signals["Pos_Estimate"] * TWO_PI, f.signals["Vel_Estimate"] * TWO_PI, None)
                return JointReading(i, q, v, None)
            if f.cmd is odrive.Cmd.HEARTBEAT:
                return AxisStatus(i, int(f.signals["Axis_Error"]), int(f.signals["Axis_State"]))
            return None  # a host -> drive command seen on the bus
        if arb_id in mc_table:
            return None  # a command to one of our motors seen on the bus
        raise MalformedFrame(f"unknown frame id 0x{arb_id:03X} on {bus}")

    def check_ranges(self, q_lo, q_hi, v_max, tau_max, kp, kd_max) -> list[str]:
        """Joints whose limits do not fit their drive's field ranges (so a limited command
        would still be clamped by the protocol)."""
        bad = []
        for i, j in enumerate(self.joints):
            r = self.ranges[i]
            if r is None:
                continue
            g = j.gear_ratio
            ends = [j.direction * g * (q - j.zero_offset) for q in (q_lo[i], q_hi[i])]
            if min(ends) < r.p_min or max(ends) > r.p_max:
                bad.append(f"{j.joint}: position limits exceed the drive's p range")
            if g * v_max[i] > min(-r.v_min, r.v_max):
                bad.append(f"{j.joint}: velocity limit exceeds the drive's v range")
            if tau_max[i] / g > min(-r.t_min, r.t_max):
                bad.append(f"{j.joint}: torque limit exceeds the drive's t range")
            if kp[i] / g**2 > r.kp_max or kd_max[i] / g**2 > r.kd_max:
                bad.append(f"{j.joint}: gains exceed the drive's kp/kd range")
        return bad
