"""A simulated robot on python-can's virtual bus: the Drake plant behind emulated drives.

The plant, its sensors and its start pose are the simulation diagram's (`hybrid_drake/sim/plant.py`:
add_plant, set_joint_gains, add_sensors, initial_state). `EmulatedDrives` stands where the
drives' firmware would: it reads frames from the virtual buses, answers them as the Mini
Cheetah controllers and ODrives do (every leg frame gets a reply; ODrives stream encoder
estimates and heartbeats), with configurable latency, drops and noise, and drives the plant's
actuators. The robot runs in its own Simulator, advanced by whoever owns the clock.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import can
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem, State

from hybrid_drake.config.controller_config import load_controller_config
from hybrid_drake.config.scenario import PlantConfig
from hybrid_drake.config.sensors_config import SensorsConfig
from hybrid_drake.hardware import mini_cheetah_motor as mc
from hybrid_drake.hardware import odrive
from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.drives import TWO_PI, Drives
from hybrid_drake.hardware.errors import MalformedFrame
from hybrid_drake.hardware.imu import ImuSample, SimulatedImu, body_to_imu, mounting_rotation
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.sim.plant import (
    add_plant,
    add_sensors,
    check_actuator_order,
    initial_state,
    set_friction,
    set_joint_gains,
)

AXIS_ERROR_ESTOP = 0x4000  # flag the emulated ODrive raises on Estop (cleared by Clear_Errors)
AXIS_ERROR_WATCHDOG = 0x800  # WATCHDOG_TIMER_EXPIRED: no frame within the axis watchdog timeout


@dataclasses.dataclass
class DriveStates:
    """Emulated firmware state, joint side: what each drive was last told."""

    active: np.ndarray  # (16,) bool: leg in motor mode / wheel axis in closed loop
    q: np.ndarray  # (16,) commanded position, rad
    v: np.ndarray
    tau: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    wheel_kd: np.ndarray  # (16,) ODrive velocity gain, joint side
    axis_error: np.ndarray  # (16,) int
    silent: np.ndarray  # (17,) bool: drive (or the IMU, last) stops answering
    queue: list  # [(due, bus, arb, data)]
    last_rx: np.ndarray = dataclasses.field(default_factory=lambda: np.full(16, -np.inf))  # what feeds the timeouts
    timeout_at: np.ndarray = dataclasses.field(default_factory=lambda: np.full(16, np.inf))  # its own timeout hit
    tick: int = 0
    next_encoder: float = 0.0
    next_heartbeat: float = 0.0
    next_imu: float = 0.0
    received: int = 0
    replies: int = 0
    dropped: int = 0
    malformed: int = 0
    clamped: int = 0
    mode_changes: list = dataclasses.field(default_factory=list)  # [(t, joint, active)]

    def __deepcopy__(self, memo) -> DriveStates:
        # The Context copies this every tick: arrays are copied, the lists hold immutable tuples.
        out = copy.copy(self)
        for name in _ARRAYS:
            setattr(out, name, getattr(self, name).copy())
        out.queue, out.mode_changes = list(self.queue), list(self.mode_changes)
        return out


_ARRAYS = ("active", "q", "v", "tau", "kp", "kd", "wheel_kd", "axis_error", "silent", "last_rx", "timeout_at")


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
        self._kpP, self._kdP, self._effort = kp_plant, kd_plant, effort
        self._hall = hall_pulses
        self._R_BI = mounting_rotation(cfg.imu.mounting_rpy)
        self._dt = cfg.virtual.plant_time_step
        self._mc = {(j.bus, j.id): i for i, j in enumerate(drives.joints) if j.driver == "mini_cheetah"}
        self._od = {(j.bus, j.id): i for i, j in enumerate(drives.joints) if j.driver == "odrive"}
        self._wheels = np.flatnonzero(drives.is_wheel)
        self._x = self.DeclareVectorInputPort("plant_state", nx)
        self._imu_ports = [self.DeclareVectorInputPort(n, k) for n, k in
                           (("imu_orientation", 4), ("imu_angular_velocity", 3), ("imu_linear_acceleration", 3))]
        z = np.zeros(16)
        s0 = DriveStates(np.zeros(16, bool), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(),
                         np.zeros(16, int), np.zeros(17, bool), [])
        self._state = self.DeclareAbstractState(AbstractValue.Make(s0))
        deps = {self.abstract_state_ticket(self._state), self.input_port_ticket(self._x.get_index())}
        self.DeclareVectorOutputPort("desired_state", 32, self._calc_desired, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("actuation", 16, self._calc_actuation, prerequisites_of_calc=deps)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, 0.0, self._update)

    # --- what the plant feels ----------------------------------------------------------------
    def _qv(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        x = self._x.Eval(context)
        return x[self._qi], x[self._vi]

    def torque(self, s: DriveStates, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint torque the drives apply (their PD with the commanded gains, saturated)."""
        kd = np.where(self.drives.is_wheel, s.wheel_kd, s.kd)
        tau = s.kp * (s.q - q) + kd * (s.v - v) + s.tau
        return np.where(s.active, np.clip(tau, -self._effort, self._effort), 0.0)

    def _calc_desired(self, context: Context, out) -> None:
        s = context.get_abstract_state(self._state).get_value()
        q, v = self._qv(context)
        kd = np.where(self.drives.is_wheel, s.wheel_kd, s.kd)
        with np.errstate(divide="ignore", invalid="ignore"):
            qd = q + np.where(self._kpP > 0, s.kp / self._kpP, 0.0) * (s.q - q)
            vd = v + np.where(self._kdP > 0, kd / self._kdP, 0.0) * (s.v - v)
        out.SetFromVector(np.concatenate([np.where(s.active, qd, q), np.where(s.active, vd, v)]))

    def _calc_actuation(self, context: Context, out) -> None:
        s = context.get_abstract_state(self._state).get_value()
        q, v = self._qv(context)
        kd = np.where(self.drives.is_wheel, s.wheel_kd, s.kd)
        extra = np.where(self._kpP > 0, 0.0, s.kp * (s.q - q)) + np.where(self._kdP > 0, 0.0, kd * (s.v - v))
        out.SetFromVector(np.where(s.active, s.tau + extra, 0.0))

    # --- the firmware's loop -----------------------------------------------------------------
    def _update(self, context: Context, state: State) -> None:
        t = context.get_time()
        s: DriveStates = state.get_mutable_abstract_state(self._state).get_mutable_value()
        s.tick += 1
        rng = np.random.default_rng((self.v_cfg.seed, s.tick))
        q, v = self._qv(context)
        tau = None
        for name, bus in self._buses.items():
            while (msg := bus.recv(0.0)) is not None:
                s.received += 1
                if tau is None:
                    tau = self.torque(s, q, v)  # at the frame's arrival, before it changes anything
                try:
                    self._handle(s, t, name, msg, q, v, tau, rng)
                except MalformedFrame:
                    s.malformed += 1
        if t + 1e-9 >= s.next_encoder:
            s.next_encoder = t + 1e-3 * self.v_cfg.encoder_rate_ms
            for i in self._wheels:
                j = self.drives.joints[i]
                p_m, v_m, _, _, _ = self.drives.to_motor(int(i), q[i], v[i], 0.0, 0.0, 0.0)
                turns = math.floor(p_m / TWO_PI * self._hall) / self._hall  # Hall counts
                vel = v_m / TWO_PI + rng.normal(0.0, self.v_cfg.velocity_noise) / TWO_PI
                self._reply(s, t, int(i), j.bus, *odrive.encoder_estimates(j.id, turns, vel), rng)
        if t + 1e-9 >= s.next_heartbeat:
            s.next_heartbeat = t + 1e-3 * self.v_cfg.heartbeat_rate_ms
            for i in self._wheels:
                j = self.drives.joints[i]
                state_ = odrive.AxisState.CLOSED_LOOP_CONTROL if s.active[i] else odrive.AxisState.IDLE
                self._reply(s, t, int(i), j.bus, *odrive.heartbeat(j.id, int(s.axis_error[i]), state_), rng)
        if t + 1e-9 >= s.next_imu:
            s.next_imu = t + 1.0 / self.v_cfg.imu_rate_hz
            if not s.silent[-1]:
                quat, gyro, acc = (p.Eval(context).copy() for p in self._imu_ports)
                sample = ImuSample(quat, gyro, acc)
                # The real IMU reports in its own, mounted, axes; the host's driver turns them back.
                self._imu.push(sample if self._R_BI is None else body_to_imu(sample, self._R_BI))
        self._timeouts(s, t)
        due = [m for m in s.queue if m[0] <= t + 1e-9]
        if due:
            s.queue = [m for m in s.queue if m[0] > t + 1e-9]
            for _, bus, arb, data in due:
                self._buses[bus].send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
                s.replies += 1

    def _timeouts(self, s: DriveStates, t: float) -> None:
        """The firmwares' own timeouts (SafetyConfig documents them): an ODrive axis goes idle
        with WATCHDOG_TIMER_EXPIRED; a Mini Cheetah controller zeroes its commands (limp)."""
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

    def _reply(self, s: DriveStates, t: float, i: int, bus: str, arb: int, data: bytes, rng) -> None:
        if s.silent[i]:
            return
        if self.v_cfg.drop_rate > 0.0 and rng.random() < self.v_cfg.drop_rate:
            s.dropped += 1
            return
        s.queue.append((t + self.v_cfg.latency, bus, arb, data))

    def _set_active(self, s: DriveStates, t: float, i: int, active: bool) -> None:
        if bool(s.active[i]) != active:
            s.mode_changes.append((t, self.drives.joints[i].joint, active))
        s.active[i] = active

    def _handle(self, s: DriveStates, t: float, bus: str, msg: can.Message, q, v, tau_all, rng) -> None:
        arb = msg.arbitration_id
        if (bus, arb) in self._mc:
            i = self._mc[(bus, arb)]
            kind = mc.classify_command(bytes(msg.data))
            if kind is mc.FrameKind.ENTER_MOTOR_MODE:
                self._set_active(s, t, i, True)
                s.kp[i] = s.kd[i] = s.tau[i] = s.v[i] = 0.0
                s.last_rx[i], s.timeout_at[i] = t, np.inf
            elif kind is mc.FrameKind.EXIT_MOTOR_MODE:
                self._set_active(s, t, i, False)
            elif kind is mc.FrameKind.COMMAND and s.active[i]:
                s.last_rx[i], s.timeout_at[i] = t, np.inf
                c = mc.unpack_command(bytes(msg.data), self.drives.ranges[i])
                j = self.drives.joints[i]
                d, g = j.direction, j.gear_ratio
                s.q[i] = d * c.position / g + j.zero_offset
                s.v[i], s.tau[i] = d * c.velocity / g, d * c.torque_ff * g
                s.kp[i], s.kd[i] = c.kp * g**2, c.kd * g**2
            tau = tau_all[i]
            vn = self.v_cfg
            p_m, v_m, t_m, _, _ = self.drives.to_motor(i, q[i] + rng.normal(0.0, vn.position_noise),
                                                       v[i] + rng.normal(0.0, vn.velocity_noise),
                                                       tau + rng.normal(0.0, vn.torque_noise), 0.0, 0.0)
            data, c = mc.pack_reply(mc.MotorReply(self.drives.joints[i].id, p_m, v_m, t_m), self.drives.ranges[i])
            s.clamped += c
            self._reply(s, t, i, bus, self.cfg.host_id, data, rng)
            return
        node, _ = odrive.split_id(arb)
        i = self._od.get((bus, node))
        if i is None:
            return  # a frame for someone else (our own replies are not echoed back)
        f = odrive.decode(arb, bytes(msg.data), msg.is_remote_frame)
        s.last_rx[i] = t  # any frame to the axis feeds its watchdog
        j = self.drives.joints[i]
        d, g = j.direction, j.gear_ratio
        if f.cmd is odrive.Cmd.SET_AXIS_STATE:
            closed = f.signals["Axis_Requested_State"] == odrive.AxisState.CLOSED_LOOP_CONTROL
            self._set_active(s, t, i, closed and s.axis_error[i] == 0)
            if s.active[i]:
                s.timeout_at[i] = np.inf
            s.v[i] = s.tau[i] = 0.0
        elif f.cmd is odrive.Cmd.SET_VEL_GAINS:
            s.wheel_kd[i] = f.signals["Vel_Gain"] * g**2 / TWO_PI
        elif f.cmd is odrive.Cmd.SET_INPUT_VEL and s.active[i]:
            s.v[i] = d * f.signals["Input_Vel"] * TWO_PI / g
            s.tau[i] = d * f.signals["Input_Torque_FF"] * g
        elif f.cmd is odrive.Cmd.SET_INPUT_TORQUE and s.active[i]:
            s.v[i], s.tau[i] = v[i], d * f.signals["Input_Torque"] * g
        elif f.cmd is odrive.Cmd.ESTOP:
            self._set_active(s, t, i, False)
            s.axis_error[i] |= AXIS_ERROR_ESTOP
        elif f.cmd is odrive.Cmd.CLEAR_ERRORS:
            s.axis_error[i] = 0


class VirtualRobot:
    """The simulated robot: plant + sensors + emulated drives, on virtual channels `<prefix>-<bus>`."""

    def __init__(self, cfg: HardwareConfig, robot: RobotModel, prefix: str, buses: dict | None = None,
                 imu: SimulatedImu | None = None):
        """`buses` (default: python-can virtual channels `<prefix>-<bus>`, the lock-step form) and
        `imu` (default: a SimulatedImu the host polls in the same process) are the robot's ends of
        the links; the separate-process form (virtual_process.py) passes its own."""
        self.cfg, self.robot, self.prefix = cfg, robot, prefix
        self.buses = buses if buses is not None else {
            name: can.Bus(interface="virtual", channel=f"{prefix}-{name}") for name in cfg.buses}
        self.imu = imu if imu is not None else SimulatedImu()
        ctrl = load_controller_config(robot.name)
        builder = DiagramBuilder()
        plant, scene_graph, instance = add_plant(builder, PlantConfig(time_step=cfg.virtual.plant_time_step), robot)
        set_joint_gains(plant, robot, ctrl)
        plant.Finalize()
        set_friction(plant, scene_graph, PlantConfig().friction)
        check_actuator_order(plant, instance, robot)
        # Only the IMU is read from these sensors; the drives report their own encoders.
        sensors = add_sensors(builder, plant, robot, 1.0 / cfg.virtual.imu_rate_hz, cfg.virtual.seed,
                              SensorsConfig(imu=cfg.virtual.imu_noise))
        nq = plant.num_positions()
        joints = [plant.GetJointByName(n) for n in robot.joint_names]
        kp, kd = (np.array(g) for g in ctrl.gains.per_joint(len(robot.legs)))
        self.drives = Drives(cfg)
        self.emulator = builder.AddNamedSystem("emulated_drives", EmulatedDrives(
            cfg, self.drives, self.buses, self.imu, np.array([j.position_start() for j in joints]),
            np.array([nq + j.velocity_start() for j in joints]), nq + plant.num_velocities(), kp, kd,
            robot.effort_limits, robot.params.hall_pulses_per_rev))
        builder.Connect(plant.get_state_output_port(), self.emulator.GetInputPort("plant_state"))
        for name in ("imu_orientation", "imu_angular_velocity", "imu_linear_acceleration"):
            builder.Connect(sensors[name], self.emulator.GetInputPort(name))
        builder.Connect(self.emulator.GetOutputPort("desired_state"), plant.get_desired_state_input_port(instance))
        builder.Connect(self.emulator.GetOutputPort("actuation"), plant.get_actuation_input_port(instance))
        self.plant, self.instance = plant, instance
        self.diagram = builder.Build()
        self.diagram.set_name("virtual_robot")
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        initial_state(plant, plant.GetMyMutableContextFromRoot(self.context), robot)
        self.simulator.Initialize()
        self._interrupted = False

    @property
    def time(self) -> float:
        return self.context.get_time()

    def advance_to(self, t: float) -> None:
        if self._interrupted:
            # A step cut short (an exception or a signal inside it) leaves Drake's Simulator
            # refusing to go on until it is initialised again; the shutdown still needs it.
            self.simulator.Initialize()
            self._interrupted = False
        if t > self.context.get_time():
            try:
                self.simulator.AdvanceTo(t)
            except BaseException:
                self._interrupted = True
                raise

    def advance_by(self, dt: float) -> None:
        self.advance_to(self.context.get_time() + dt)

    def _states(self) -> DriveStates:
        return self.emulator.GetMyContextFromRoot(self.context).get_abstract_state(0).get_value()

    def silence(self, name: str) -> None:
        """Fault injection: drive `name` (a joint) or "imu" stops answering."""
        ctx = self.emulator.GetMyMutableContextFromRoot(self.context)
        s = ctx.get_mutable_abstract_state(0).get_mutable_value()
        names = [j.joint for j in self.drives.joints] + ["imu"]
        s.silent[names.index(name)] = True

    def send_garbage(self, bus: str, frames: list[tuple[int, bytes]]) -> None:
        """Fault injection: frames no drive would send, onto `bus` towards the host."""
        for arb, data in frames:
            self.buses[bus].send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    def summary(self) -> dict:
        """The run summary's `virtual` section."""
        s = self.drive_states()
        return {"replies": s.replies, "dropped": s.dropped, "received": s.received, "malformed": s.malformed,
                "base_xyz": self.base_position().round(4).tolist(),
                "active_drives": [n for n, a in self.active().items() if a]}

    def drive_states(self) -> DriveStates:
        return self._states()

    def active(self) -> dict[str, bool]:
        """Which drives are in motor mode (legs) or closed loop (wheels)."""
        s = self._states()
        return {j.joint: bool(a) for j, a in zip(self.drives.joints, s.active, strict=True)}

    def base_position(self) -> np.ndarray:
        pc = self.plant.GetMyContextFromRoot(self.context)
        return self.plant.EvalBodyPoseInWorld(pc, self.plant.GetBodyByName(self.robot.params.base_link)).translation()

    def joint_positions(self) -> np.ndarray:
        pc = self.plant.GetMyContextFromRoot(self.context)
        return np.array([self.plant.GetJointByName(n).get_angle(pc) if i % 4 < 3 else 0.0
                         for i, n in enumerate(self.robot.joint_names)])

    def close(self) -> None:
        for bus in self.buses.values():
            bus.shutdown()
