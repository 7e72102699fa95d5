"""The robot's 16 drives as the host sees them: joint units <-> frames, per the config.

`Drives` holds only configuration (ids, directions, ratios, ranges): no mutable state,
so the LeafSystem and the start-up/shutdown procedures can share one instance.
Frames are `(bus_name, arbitration_id, data)` triples; the caller owns the buses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybrid_drake.hardware.config import HardwareConfig, JointConfig
from hybrid_drake.hardware.protocols import frame_kernels as fk
from hybrid_drake.hardware.protocols import mini_cheetah_motor as mc
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.protocols.can_io import RxFrame
from hybrid_drake.hardware.protocols.errors import MalformedFrame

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
        # The tick's frames in batches (frame_kernels): the configuration as arrays, once.
        self.direction = np.array([float(j.direction) for j in self.joints])
        self.gear = np.array([float(j.gear_ratio) for j in self.joints])
        self.zero = np.array([float(j.zero_offset) for j in self.joints])
        self.legs = np.flatnonzero(~self.is_wheel)
        self.wheels = np.flatnonzero(self.is_wheel)
        self.range_rows = np.zeros((16, 10))
        for i in self.legs:
            r = self.ranges[i]
            self.range_rows[i] = (r.p_min, r.p_max, r.v_min, r.v_max, r.kp_min, r.kp_max, r.kd_min, r.kd_max,
                                  r.t_min, r.t_max)
        self._leg_ranges = np.ascontiguousarray(self.range_rows[self.legs])
        self._wheel_lim = np.array([[self.axis_limits[i].vel_limit, self.axis_limits[i].torque_limit]
                                    for i in self.wheels]).reshape(-1, 2)
        self._leg_fields = np.zeros((len(self.legs), 5))
        self._leg_bytes = np.zeros((len(self.legs), 8), np.uint8)
        self.codec = {c: odrive.SignalTable(c) for c in (odrive.Cmd.SET_INPUT_VEL, odrive.Cmd.GET_ENCODER_ESTIMATES,
                                                          odrive.Cmd.HEARTBEAT)}
        self._vel = self.codec[odrive.Cmd.SET_INPUT_VEL]
        self._vel_values = np.zeros(len(self._vel.index))
        self._vel_slots = (self._vel.index["Input_Vel"], self._vel.index["Input_Torque_FF"])
        self._wheel_bytes = np.zeros(self._vel.length, np.uint8)
        self._leg_meta = [(self.joints[i].bus, self.joints[i].id) for i in self.legs]
        self._wheel_meta = [(self.joints[i].bus, odrive.arbitration_id(self.joints[i].id, odrive.Cmd.SET_INPUT_VEL))
                            for i in self.wheels]
        enc, hb = self.codec[odrive.Cmd.GET_ENCODER_ESTIMATES], self.codec[odrive.Cmd.HEARTBEAT]
        self._enc_slots = (enc.index["Pos_Estimate"], enc.index["Vel_Estimate"])
        self._hb_slots = (hb.index["Axis_Error"], hb.index["Axis_State"])
        self._sig_out = np.zeros(8)
        self._host = cfg.host_id
        fk.warm()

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
        """One frame per drive (config order) from joint-side arrays of 16 (already limited);
        returns the frames and how many fields the protocol ranges had to clamp (0 when the
        config's limits fit the ranges, which `check_ranges` verifies). The bytes are
        mini_cheetah_motor.pack_command's and odrive.set_input_vel's (frame_kernels, compiled);
        a non-finite value raises ValueError, as theirs do."""
        d, g, lg = self.direction, self.gear, self.legs
        f = self._leg_fields
        f[:, 0] = (d * g * (np.asarray(q, float) - self.zero))[lg]
        f[:, 1] = (d * g * np.asarray(v, float))[lg]
        f[:, 2] = (np.asarray(kp, float) / g**2)[lg]
        f[:, 3] = (np.asarray(kd, float) / g**2)[lg]
        f[:, 4] = (d * np.asarray(tau, float) / g)[lg]
        clamped = fk.mc_pack_commands(f, self._leg_ranges, self._leg_bytes)
        if clamped < 0:
            raise ValueError("non-finite field in a leg command")
        rows = self._leg_bytes.tobytes()
        frames: list[Frame] = [None] * 16  # type: ignore[list-item]
        for k, i in enumerate(lg):
            frames[i] = (*self._leg_meta[k], rows[8 * k:8 * k + 8])
        vals, (kv, kt) = self._vel_values, self._vel_slots
        for k, i in enumerate(self.wheels):
            vel = d[i] * g[i] * v[i] / TWO_PI
            t_m = d[i] * tau[i] / g[i]
            if not (math.isfinite(vel) and math.isfinite(t_m)):
                raise ValueError(f"non-finite set-point {vel}, {t_m}")
            vlim, tlim = self._wheel_lim[k]
            vals[kv], vals[kt] = min(max(vel, -vlim), vlim), min(max(t_m, -tlim), tlim)
            clamped += int(vals[kv] != vel) + int(vals[kt] != t_m)
            fk.le_pack(self._vel.table, vals, self._wheel_bytes)
            frames[i] = (*self._wheel_meta[k], self._wheel_bytes.tobytes())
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

    def decode_batch(self, bus: str, frames: list[RxFrame]) -> tuple[list[int], list[float], list[float],
                                                                     list[AxisStatus], int]:
        """`decode_all` of one bus."""
        return self.decode_all([(bus, frames)])

    def decode_all(self, batches: list[tuple[str, list[RxFrame]]]) -> tuple[list[int], list[float], list[float],
                                                                              list[AxisStatus], int]:
        """What `decode` makes of each frame of each (bus, frames) batch, a tick's worth at once:
        joint indices, positions and velocities of the readings (leg replies after the ODrives'
        readings, each in arrival order), the axis statuses, and how many frames were malformed.
        The leg replies of every bus are unpacked by one compiled call, ODrive frames through the
        DBC's signal tables; other frames go through `decode`."""
        joints: list[int] = []
        q: list[float] = []
        v: list[float] = []
        statuses: list[AxisStatus] = []
        malformed = 0
        legs: list[int] = []
        leg_data: list[bytes] = []
        out = self._sig_out
        enc_p, enc_v = self._enc_slots
        for bus, frames in batches:
            mc_table = self._mc_by_bus.get(bus, {})
            od_table = self._od_by_bus.get(bus, {})
            for arb, data, remote, bad in frames:
                if bad:
                    malformed += 1
                    continue
                if mc_table and arb == self._host and not remote:
                    i = mc_table.get(data[0]) if len(data) == mc.REPLY_LENGTH else None
                    if i is None:
                        malformed += 1
                    else:
                        legs.append(i)
                        leg_data.append(data)
                    continue
                node, cmd = arb >> odrive.NODE_SHIFT, arb & odrive.CMD_MASK
                i = od_table.get(node)
                table = self.codec.get(cmd) if i is not None and not remote else None
                if table is not None and cmd != odrive.Cmd.SET_INPUT_VEL:
                    if len(data) != table.length or not fk.le_unpack(table.table, np.frombuffer(data, np.uint8),
                                                                      out):
                        malformed += 1
                    elif cmd == odrive.Cmd.GET_ENCODER_ESTIMATES:
                        joints.append(i)
                        q.append(self.direction[i] * out[enc_p] * TWO_PI / self.gear[i] + self.zero[i])
                        v.append(self.direction[i] * out[enc_v] * TWO_PI / self.gear[i])
                    else:
                        statuses.append(AxisStatus(i, int(out[self._hb_slots[0]]), int(out[self._hb_slots[1]])))
                    continue
                try:
                    r = self.decode(bus, arb, data, remote)
                except MalformedFrame:
                    malformed += 1
                    continue
                if isinstance(r, JointReading):
                    joints.append(r.joint), q.append(r.position), v.append(r.velocity)
                elif isinstance(r, AxisStatus):
                    statuses.append(r)
        if legs:
            idx = np.array(legs)
            raw = np.frombuffer(b"".join(leg_data), np.uint8).reshape(-1, mc.REPLY_LENGTH)
            pvt = np.empty((len(legs), 3))
            fk.mc_unpack_replies(raw, self.range_rows[idx], pvt)
            d, g = self.direction[idx], self.gear[idx]
            joints += legs
            q += (d * pvt[:, 0] / g + self.zero[idx]).tolist()
            v += (d * pvt[:, 1] / g).tolist()
        return joints, q, v, statuses, malformed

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
