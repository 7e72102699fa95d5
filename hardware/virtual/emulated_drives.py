"""The 16 drives' firmware, emulated (`EmulatedDrives`): what the virtual robot (virtual_robot.py)
puts between its buses and the Drake plant. It reads frames from the buses, answers them as the
Mini Cheetah controllers and ODrives do (every leg frame gets a reply; ODrives stream encoder
estimates and heartbeats), with configurable latency, drops and noise, keeps the firmwares' own
timeouts, and drives the plant's actuators. A step's frames are handled a batch at a time
(frame_kernels, can_io).
"""

from __future__ import annotations

import can
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem, State, ValueProducer

from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.protocols import frame_kernels as fk
from hybrid_drake.hardware.protocols import mini_cheetah_motor as mc
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.protocols.can_io import recv_batch, send_batch
from hybrid_drake.hardware.protocols.errors import MalformedFrame
from hybrid_drake.hardware.protocols.imu import ImuSample, SimulatedImu, body_to_imu, mounting_rotation
from hybrid_drake.hardware.robot.drives import TWO_PI, Drives
from hybrid_drake.hardware.virtual.drive_kernels import any_stale, drive_outputs, drive_torque
from hybrid_drake.model.jit import warm_up
from hybrid_drake.sim.sensors import NOISE_TABLE, noise_table

AXIS_ERROR_ESTOP = 0x4000  # flag the emulated ODrive raises on Estop (cleared by Clear_Errors)
AXIS_ERROR_WATCHDOG = 0x800  # WATCHDOG_TIMER_EXPIRED: no frame within the axis watchdog timeout


_SPECIAL = (mc.ENTER_MOTOR_MODE, mc.EXIT_MOTOR_MODE, mc.SET_ZERO)  # leg frames that are not commands
_ROWS = ("q", "v", "tau", "kp", "kd", "wheel_kd", "last_rx", "timeout_at")  # rows of DriveStates.rows
_COUNTS = ("tick", "received", "replies", "dropped", "malformed", "clamped")


class DriveStates:
    """Emulated firmware state, joint side: what each drive was last told.

    Arrays of 16 (joint order): `active` (bool: leg in motor mode / wheel axis in closed loop);
    `q`, `v`, `tau`, `kp`, `kd` (commanded, joint side), `wheel_kd` (ODrive velocity gain, joint
    side), `last_rx` (what feeds the timeouts), `timeout_at` (its own timeout hit), all views of
    one (8, 16) array `rows`; `axis_error` (int); `silent` (17, bool: a drive, or the IMU last,
    stops answering). `queue` [(due, bus, arb, data)] and `mode_changes` [(t, joint, active)];
    next_encoder / next_heartbeat / next_imu (s) and the counters.
    """

    __slots__ = ("rows", "active", "axis_error", "silent", "queue", "mode_changes", "next_encoder",
                 "next_heartbeat", "next_imu", *_ROWS, *_COUNTS)

    def __init__(self) -> None:
        self.rows = np.zeros((len(_ROWS), 16))
        self.rows[_ROWS.index("last_rx")] = -np.inf
        self.rows[_ROWS.index("timeout_at")] = np.inf
        self.active, self.axis_error, self.silent = np.zeros(16, bool), np.zeros(16, int), np.zeros(17, bool)
        self.queue, self.mode_changes = [], []
        self.next_encoder = self.next_heartbeat = self.next_imu = 0.0
        for name in _COUNTS:
            setattr(self, name, 0)
        self._views()

    def _views(self) -> None:
        for k, name in enumerate(_ROWS):
            setattr(self, name, self.rows[k])

    def __deepcopy__(self, memo) -> DriveStates:
        # Drake's unrestricted update copies this twice a step: four array copies and views of the
        # rows, not eleven arrays and a dataclass; the lists hold immutable tuples.
        out = DriveStates.__new__(DriveStates)
        out.rows, out.active, out.axis_error, out.silent = (self.rows.copy(), self.active.copy(),
                                                            self.axis_error.copy(), self.silent.copy())
        out.queue, out.mode_changes = list(self.queue), list(self.mode_changes)
        out.next_encoder, out.next_heartbeat, out.next_imu = self.next_encoder, self.next_heartbeat, self.next_imu
        for name in _COUNTS:
            setattr(out, name, getattr(self, name))
        out._views()
        return out


class EmulatedDrives(LeafSystem):
    """The 16 drives' firmware between the virtual buses and the plant.

    Input ports:
      plant_state (nq + nv): the plant's state (the drives' encoders read it).
      imu_orientation (4), imu_angular_velocity (3), imu_linear_acceleration (3): the
        simulated IMU, streamed to the host's SimulatedImu driver.
    Output ports (from the drives' state and the plant state, for the plant's PD actuators):
      desired_state (32): set-points that make the plant's fixed-gain PD act with the gains
        each frame carried; actuation (16): feed-forward torque.
    """

    def __init__(self, cfg: HardwareConfig, drives: Drives, buses: dict[str, can.BusABC], imu: SimulatedImu,
                 q_index: np.ndarray, v_index: np.ndarray, nx: int, kp_plant: np.ndarray, kd_plant: np.ndarray,
                 effort: np.ndarray, hall_pulses: int):
        super().__init__()
        self.cfg, self.v_cfg, self.drives = cfg, cfg.virtual, drives
        self._buses, self._imu = buses, imu
        self._qi, self._vi = q_index, v_index
        self._hall = hall_pulses
        self._R_BI = mounting_rotation(cfg.imu.mounting_rpy)
        self._dt = cfg.virtual.plant.time_step
        self._mc = {(j.bus, j.id): i for i, j in enumerate(drives.joints) if j.driver == "mini_cheetah"}
        self._od = {(j.bus, j.id): i for i, j in enumerate(drives.joints) if j.driver == "odrive"}
        self._wheels = np.flatnonzero(drives.is_wheel)
        # The per-step frame work in batches (frame_kernels), from the configuration once.
        self._mc_ids = np.array([float(j.id) for j in drives.joints])
        self._bus_of = [j.bus for j in drives.joints]
        enc = drives.codec[odrive.Cmd.GET_ENCODER_ESTIMATES]
        self._enc = enc
        self._enc_slots = (enc.index["Pos_Estimate"], enc.index["Vel_Estimate"])
        self._enc_arb = [odrive.arbitration_id(drives.joints[i].id, odrive.Cmd.GET_ENCODER_ESTIMATES)
                         for i in self._wheels]
        self._vel = drives.codec[odrive.Cmd.SET_INPUT_VEL]
        self._vel_slots = (self._vel.index["Input_Vel"], self._vel.index["Input_Torque_FF"])
        self._sig = np.zeros(8)
        # Noise as the simulation's sensors draw it (sim/sensors.noise_table): tables drawn once from
        # the seed, a row per step, so a run is reproducible and costs no RNG per step.
        seed = cfg.virtual.seed
        self._reply_noise = noise_table(seed, 20, 48)  # (joint, position / velocity / torque)
        self._encoder_noise = noise_table(seed, 21, 16)
        self._drop_draws = np.random.default_rng((seed, 22)).random((NOISE_TABLE, 32))  # reply slots
        self._enc_bytes = np.zeros((len(self._wheels), 8), np.uint8)  # scratch: a step's encoder frames
        self._kpP, self._kdP = np.ascontiguousarray(kp_plant, float), np.ascontiguousarray(kd_plant, float)
        self._g2 = np.array([j.gear_ratio**2 for j in drives.joints])  # as the per-frame form squared them
        sc = cfg.safety
        self._shortest = float(min(sc.odrive_watchdog_timeout, sc.mini_cheetah_can_timeout or np.inf))
        self._effort = np.ascontiguousarray(effort, float)
        self._is_wheel = np.ascontiguousarray(drives.is_wheel, bool)
        z, out, b = np.zeros(16), np.zeros(48), np.zeros(16, bool)
        warm_up((fk.le_pack_rows, (self._enc.table, np.zeros((len(self._wheels), len(self._enc.table))),
                                   self._enc_bytes)),
                (drive_torque, (z, z, b, b, z, z, z, z, z, z, z, z)),
                (drive_outputs, (z, z, z, z, z, z, z, z, z, z, out[:32], out[32:])),
                (any_stale, (0.0, z, np.zeros(16, bool), 1.0)))
        self._x = self.DeclareVectorInputPort("plant_state", nx)
        self._imu_ports = [self.DeclareVectorInputPort(n, k) for n, k in
                           (("imu_orientation", 4), ("imu_angular_velocity", 3), ("imu_linear_acceleration", 3))]
        s0 = DriveStates()
        self._state = self.DeclareAbstractState(AbstractValue.Make(s0))
        deps = {self.abstract_state_ticket(self._state), self.input_port_ticket(self._x.get_index())}
        # Both outputs from one evaluation a step (a cache entry: desired state, then actuation).
        self._out_cache = self.DeclareCacheEntry("drive_outputs", ValueProducer(
            allocate=lambda: AbstractValue.Make(np.zeros(48)), calc=self._calc_outputs), deps)
        dep = {self._out_cache.ticket()}
        self.DeclareVectorOutputPort("desired_state", 32, self._calc_desired, prerequisites_of_calc=dep)
        self.DeclareVectorOutputPort("actuation", 16, self._calc_actuation, prerequisites_of_calc=dep)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, 0.0, self._update)

    # --- what the plant feels ----------------------------------------------------------------
    def _qv(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        x = self._x.Eval(context)
        return x[self._qi], x[self._vi]

    def torque(self, s: DriveStates, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint torque the drives apply (their PD with the commanded gains, saturated)."""
        tau = np.empty(16)
        drive_torque(q, v, s.active, self._is_wheel, s.q, s.v, s.tau, s.kp, s.kd, s.wheel_kd, self._effort, tau)
        return tau

    def _calc_outputs(self, context: Context, value: AbstractValue) -> None:
        s = context.get_abstract_state(self._state).get_value()
        q, v = self._qv(context)
        kd = np.where(self.drives.is_wheel, s.wheel_kd, s.kd)
        both = value.get_mutable_value()
        drive_outputs(q, v, s.active.astype(float), s.q, s.v, s.tau, s.kp, kd, self._kpP, self._kdP, both[:32],
                      both[32:])

    def _calc_desired(self, context: Context, out) -> None:
        out.SetFromVector(self._out_cache.Eval(context)[:32])

    def _calc_actuation(self, context: Context, out) -> None:
        out.SetFromVector(self._out_cache.Eval(context)[32:])

    # --- the firmware's loop -----------------------------------------------------------------
    def _update(self, context: Context, state: State) -> None:
        t = context.get_time()
        s: DriveStates = state.get_mutable_abstract_state(self._state).get_mutable_value()
        s.tick += 1
        row = s.tick % NOISE_TABLE  # this step's row of the noise tables (no RNG per step)
        q, v = self._qv(context)
        tau = None
        leg_frames: list[tuple[int, bytes]] = []  # (joint, data) in arrival order: handled after the loop
        for name, bus in self._buses.items():
            for arb, data, remote, bad in recv_batch(bus):
                s.received += 1
                if tau is None:
                    tau = self.torque(s, q, v)  # at the frame's arrival, before it changes anything
                try:
                    if bad:
                        raise MalformedFrame("not a standard data frame")
                    i = self._mc.get((name, arb))
                    if i is not None:
                        leg_frames.append((i, data))
                    else:
                        self._handle_odrive(s, t, name, arb, data, remote, v)
                except MalformedFrame:
                    s.malformed += 1
        legs = self._handle_legs(s, t, leg_frames) if leg_frames else []  # each gets a reply
        if legs:
            self._leg_replies(s, t, np.array(legs), q, v, tau, row)
        if t + 1e-9 >= s.next_encoder:
            s.next_encoder = t + 1e-3 * self.v_cfg.encoder_rate_ms
            self._encoder_estimates(s, t, q, v, row)
        if t + 1e-9 >= s.next_heartbeat:
            s.next_heartbeat = t + 1e-3 * self.v_cfg.heartbeat_rate_ms
            for i in self._wheels:
                j = self.drives.joints[i]
                state_ = odrive.AxisState.CLOSED_LOOP_CONTROL if s.active[i] else odrive.AxisState.IDLE
                self._reply(s, t, int(i), j.bus, *odrive.heartbeat(j.id, int(s.axis_error[i]), state_), row,
                            16 + int(i))
        if t + 1e-9 >= s.next_imu:
            s.next_imu = t + 1.0 / self.v_cfg.imu_rate_hz
            if not s.silent[-1]:
                quat, gyro, acc = (p.Eval(context).copy() for p in self._imu_ports)
                sample = ImuSample(quat, gyro, acc)
                # The real IMU reports in its own, mounted, axes; the host's driver turns them back.
                self._imu.push(sample if self._R_BI is None else body_to_imu(sample, self._R_BI))
        self._timeouts(s, t)
        if s.queue and s.queue[0][0] <= t + 1e-9:
            due = [m for m in s.queue if m[0] <= t + 1e-9]
            s.queue = [m for m in s.queue if m[0] > t + 1e-9]
            per_bus: dict[str, list[tuple[int, bytes]]] = {}
            for _, bus, arb, data in due:
                per_bus.setdefault(bus, []).append((arb, data))
            for bus, frames in per_bus.items():  # one batch per bus and step (can_io)
                sent, _ = send_batch(self._buses[bus], frames, timeout=None)  # a drive's reply waits for the bus
                s.replies += sent

    def _leg_replies(self, s: DriveStates, t: float, idx: np.ndarray, q, v, tau, row: int) -> None:
        """Every leg frame's reply: the measured joint (with noise) in motor units, packed by one call."""
        vn = self.v_cfg
        noise = self._reply_noise[row].reshape(16, 3)[idx] * (vn.position_noise, vn.velocity_noise, vn.torque_noise)
        dr = self.drives
        d, g = dr.direction[idx], dr.gear[idx]
        fields = np.empty((len(idx), 3))
        fields[:, 0] = d * g * (q[idx] + noise[:, 0] - dr.zero[idx])
        fields[:, 1] = d * g * (v[idx] + noise[:, 1])
        fields[:, 2] = d * (tau[idx] + noise[:, 2]) / g
        out = np.empty((len(idx), mc.REPLY_LENGTH), np.uint8)
        s.clamped += fk.mc_pack_replies(self._mc_ids[idx], fields, np.ascontiguousarray(dr.range_rows[idx]), out)
        rows = out.tobytes()
        for k, i in enumerate(idx):
            self._reply(s, t, int(i), self._bus_of[i], self.cfg.host_id, rows[6 * k:6 * k + 6], row, int(i))

    def _encoder_estimates(self, s: DriveStates, t: float, q, v, row: int) -> None:
        """The ODrives' cyclic Get_Encoder_Estimates: Hall-count positions, noisy velocities (turns)."""
        w, dr = self._wheels, self.drives
        p_m = dr.direction[w] * dr.gear[w] * (q[w] - dr.zero[w])
        v_m = dr.direction[w] * dr.gear[w] * v[w]
        turns = np.floor(p_m / TWO_PI * self._hall) / self._hall  # Hall counts
        vel = (v_m + self.v_cfg.velocity_noise * self._encoder_noise[row, w]) / TWO_PI
        kp, kv = self._enc_slots
        values = np.zeros((len(w), len(self._enc.table)))
        values[:, kp], values[:, kv] = turns, vel
        fk.le_pack_rows(self._enc.table, values, self._enc_bytes)  # all wheels in one call
        packed, n = self._enc_bytes.tobytes(), self._enc_bytes.shape[1]
        for k, i in enumerate(w):
            self._reply(s, t, int(i), self._bus_of[i], self._enc_arb[k], packed[n * k:n * k + self._enc.length],
                        row, int(i))

    def _timeouts(self, s: DriveStates, t: float) -> None:
        """The firmwares' own timeouts (SafetyConfig documents them): an ODrive axis goes idle
        with WATCHDOG_TIMER_EXPIRED; a Mini Cheetah controller zeroes its commands (limp)."""
        if not any_stale(t, s.last_rx, s.active, self._shortest):  # every drive heard lately: nothing times out
            return
        sc = self.cfg.safety
        for i in np.flatnonzero(s.active & np.isinf(s.timeout_at)):
            if self.drives.is_wheel[i]:
                if t - s.last_rx[i] > sc.odrive_watchdog_timeout:
                    self._set_active(s, t, int(i), False)
                    s.axis_error[i] |= AXIS_ERROR_WATCHDOG
                    s.timeout_at[i] = t
            elif sc.mini_cheetah_can_timeout is not None and t - s.last_rx[i] > sc.mini_cheetah_can_timeout:
                s.q[i] = s.v[i] = s.kp[i] = s.kd[i] = s.tau[i] = 0.0
                s.timeout_at[i] = t

    def _reply(self, s: DriveStates, t: float, i: int, bus: str, arb: int, data: bytes, row: int,
               slot: int) -> None:
        """Queues a reply of drive i, or drops it (drop_rate: the uniform table's [row, slot])."""
        if s.silent[i]:
            return
        if self.v_cfg.drop_rate > 0.0 and self._drop_draws[row, slot] < self.v_cfg.drop_rate:
            s.dropped += 1
            return
        s.queue.append((t + self.v_cfg.latency, bus, arb, data))

    def _set_active(self, s: DriveStates, t: float, i: int, active: bool) -> None:
        if bool(s.active[i]) != active:
            s.mode_changes.append((t, self.drives.joints[i].joint, active))
        s.active[i] = active

    def _handle_legs(self, s: DriveStates, t: float, frames: list[tuple[int, bytes]]) -> list[int]:
        """The Mini Cheetah controllers' receipt of one step's frames, in arrival order (a frame
        touches only its own joint, so after the ODrives' frames is the same); returns the joints
        that reply (_leg_replies). The command frames are unpacked in one call."""
        cmds = [k for k, (_, data) in enumerate(frames) if len(data) == mc.COMMAND_LENGTH and data not in _SPECIAL]
        if cmds:
            idx = np.array([frames[k][0] for k in cmds])
            c = np.empty((len(cmds), 5))
            raw = np.frombuffer(b"".join(frames[k][1] for k in cmds), np.uint8).reshape(-1, 8)
            fk.mc_unpack_commands(raw, self.drives.range_rows[idx], c)
            dr = self.drives
            d, g, g2 = dr.direction[idx], dr.gear[idx], self._g2[idx]
            # joint side: q, v, tau, kp, kd (the rows of the per-frame arithmetic, in its order)
            joint = np.stack([d * c[:, 0] / g + dr.zero[idx], d * c[:, 1] / g, d * c[:, 4] * g, c[:, 2] * g2,
                              c[:, 3] * g2], axis=1).tolist()
        legs, n = [], 0
        for i, data in frames:
            if len(data) != mc.COMMAND_LENGTH:
                s.malformed += 1
                continue
            legs.append(i)
            if data == mc.ENTER_MOTOR_MODE:
                self._set_active(s, t, i, True)
                s.kp[i] = s.kd[i] = s.tau[i] = s.v[i] = 0.0
                s.last_rx[i], s.timeout_at[i] = t, np.inf
            elif data == mc.EXIT_MOTOR_MODE:
                self._set_active(s, t, i, False)
            elif data != mc.SET_ZERO:
                if s.active[i]:
                    s.last_rx[i], s.timeout_at[i] = t, np.inf
                    s.q[i], s.v[i], s.tau[i], s.kp[i], s.kd[i] = joint[n]
                n += 1
        return legs

    def _handle_odrive(self, s: DriveStates, t: float, bus: str, arb: int, data: bytes, remote: bool, v) -> None:
        node = arb >> odrive.NODE_SHIFT
        i = self._od.get((bus, node))
        if i is None:
            return  # a frame for someone else (our own replies are not echoed back)
        j = self.drives.joints[i]
        d, g = j.direction, j.gear_ratio
        if arb & odrive.CMD_MASK == odrive.Cmd.SET_INPUT_VEL and not remote:  # every tick: the DBC's table
            if len(data) != self._vel.length or not fk.le_unpack(self._vel.table, np.frombuffer(data, np.uint8),
                                                                  self._sig):
                raise MalformedFrame("Set_Input_Vel: wrong length or a non-finite value")
            s.last_rx[i] = t
            if s.active[i]:
                s.v[i] = d * self._sig[self._vel_slots[0]] * TWO_PI / g
                s.tau[i] = d * self._sig[self._vel_slots[1]] * g
            return
        f = odrive.decode(arb, data, remote)
        s.last_rx[i] = t  # any frame to the axis feeds its watchdog
        if f.cmd is odrive.Cmd.SET_AXIS_STATE:
            closed = f.signals["Axis_Requested_State"] == odrive.AxisState.CLOSED_LOOP_CONTROL
            self._set_active(s, t, i, closed and s.axis_error[i] == 0)
            if s.active[i]:
                s.timeout_at[i] = np.inf
            s.v[i] = s.tau[i] = 0.0
        elif f.cmd is odrive.Cmd.SET_VEL_GAINS:
            s.wheel_kd[i] = f.signals["Vel_Gain"] * g**2 / TWO_PI
        elif f.cmd is odrive.Cmd.SET_INPUT_TORQUE and s.active[i]:
            s.v[i], s.tau[i] = v[i], d * f.signals["Input_Torque"] * g
        elif f.cmd is odrive.Cmd.ESTOP:
            self._set_active(s, t, i, False)
            s.axis_error[i] |= AXIS_ERROR_ESTOP
        elif f.cmd is odrive.Cmd.CLEAR_ERRORS:
            s.axis_error[i] = 0
