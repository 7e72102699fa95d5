"""hardware/<robot>.yaml: the robot side's configuration, loaded strictly.

Joint angles, rates and torques in the controller are URDF joint quantities. A drive sees

    motor_position = direction * gear_ratio * (q - zero_offset)
    motor_velocity = direction * gear_ratio * qdot
    motor_torque   = direction * tau / gear_ratio
    motor_kp, kd   = kp / gear_ratio^2, kd / gear_ratio^2

where `gear_ratio` is the reduction outside the drive's own reporting (the knee belt of
the Mini Cheetah; the drive itself already reports at its gearbox output). ODrive
quantities are in turns, so wheels also convert rad <-> turns.

Limits come from the URDF (via RobotModel); a joint may tighten them here, never widen.
The joint PD gains are the controller tree's `gains:` (models/<robot>/controller.yaml, the same the
simulated plant uses; `controller:` here overrides it as a scenario's does), which JointLimits gets.

What a run does is written as in a scenario, with the scenario's dataclasses: `commands:`,
`controller:`, `estimator:`, and for the simulated robot `virtual.plant` and `virtual.sensors.imu`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from hybrid_drake.config.controller_config import ControllerConfig
from hybrid_drake.config.estimator_config import EstimatorChoice
from hybrid_drake.config.scenario import CommandEntry, PlantConfig, check_timeline
from hybrid_drake.config.sensors_config import ImuNoise
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.protocols.mini_cheetah_motor import MotorRanges
from hybrid_drake.hardware.timing.realtime import RealtimeConfig


def _within(key: str, v: float, lo: float, hi: float, unit: str, lo_open: bool = False) -> list[tuple[str, str]]:
    """(key, problem) unless lo <= v <= hi (lo < v when `lo_open`). Written so that NaN fails:
    a check like `v <= 0` let `.nan` switch off the watchdogs."""
    ok = (lo < v if lo_open else lo <= v) and v <= hi
    return [] if ok else [(key, f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}, got {v}")]


@dataclass
class BusConfig:
    channel: str  # e.g. can0 (socketcan), or a virtual channel name
    interface: str = "socketcan"  # python-can interface name
    bitrate: int = 1_000_000  # bit/s

    def check(self) -> list[tuple[str, str]]:
        return [("bitrate", "must be one of 125000, 250000, 500000, 1000000")] if self.bitrate not in (
            125_000, 250_000, 500_000, 1_000_000) else []


@dataclass
class RangesConfig:
    """Field ranges programmed into a Mini Cheetah motor controller (its firmware defaults)."""

    p: list[float] = field(default_factory=lambda: [-12.5, 12.5])  # rad
    v: list[float] = field(default_factory=lambda: [-65.0, 65.0])  # rad/s
    kp: list[float] = field(default_factory=lambda: [0.0, 500.0])  # N m/rad
    kd: list[float] = field(default_factory=lambda: [0.0, 5.0])  # N m s/rad
    t: list[float] = field(default_factory=lambda: [-18.0, 18.0])  # N m

    def check(self) -> list[tuple[str, str]]:
        out = [(k, "needs [min, max], finite, with min < max") for k, v in vars(self).items()
               if len(v) != 2 or not (-1e4 < v[0] < v[1] < 1e4)]
        out += [(k, "gains cannot be negative: min must be 0") for k in ("kp", "kd")
                if len(getattr(self, k)) == 2 and getattr(self, k)[0] != 0.0]
        return out

    def ranges(self) -> MotorRanges:
        return MotorRanges(self.p[0], self.p[1], self.v[0], self.v[1], self.kp[0], self.kp[1],
                           self.kd[0], self.kd[1], self.t[0], self.t[1])


@dataclass
class JointConfig:
    joint: str  # URDF joint name, e.g. FR_knee
    driver: Literal["mini_cheetah", "odrive"]
    bus: str  # a key of `buses`
    id: int  # motor controller CAN id, or ODrive node id
    direction: int = 1  # +1 or -1
    zero_offset: float = 0.0  # rad, joint angle at which the drive reads zero
    gear_ratio: float = 1.0  # reduction between the drive's reported angle and the joint
    position_limits: list[float] | None = None  # rad, [lower, upper], inside the URDF's
    velocity_limit: float | None = None  # rad/s, below the URDF's
    torque_limit: float | None = None  # N m, below the URDF's
    ranges: RangesConfig | None = None  # mini_cheetah only; default `motor_ranges`

    def check(self) -> list[tuple[str, str]]:
        out = []
        if self.direction not in (1, -1):
            out.append(("direction", "must be 1 or -1"))
        out += _within("gear_ratio", self.gear_ratio, 0.0, 100.0, "", lo_open=True)
        out += _within("zero_offset", self.zero_offset, -2.0 * math.pi, 2.0 * math.pi, "rad")
        if self.position_limits is not None and (
                len(self.position_limits) != 2
                or not -2.0 * math.pi <= self.position_limits[0] < self.position_limits[1] <= 2.0 * math.pi):
            out.append(("position_limits", "needs [lower, upper], finite rad, with lower < upper"))
        for key in ("velocity_limit", "torque_limit"):
            v = getattr(self, key)
            if v is not None:
                out += _within(key, v, 0.0, 1e3, "(and no more than the URDF's)", lo_open=True)
        if self.driver == "mini_cheetah" and not 1 <= self.id <= 0x7FF:
            out.append(("id", "a motor controller id is 1..2047"))
        if self.driver == "odrive" and not 0 <= self.id <= odrive.MAX_NODE_ID:
            out.append(("id", f"an ODrive node id is 0..{odrive.MAX_NODE_ID}"))
        return out

    def arbitration_ids(self) -> set[int]:
        """Every frame id this drive uses on its bus (for the collision check)."""
        if self.driver == "mini_cheetah":
            return {self.id}
        return {odrive.arbitration_id(self.id, c) for c in odrive.Cmd}


@dataclass
class ImuConfig:
    driver: Literal["simulated", "microstrain_mip"] = "simulated"
    port: str = "/dev/ttyACM0"  # serial port of a MicroStrain 3DM-GX5 (microstrain_mip)
    baudrate: int = 921600
    # rad, roll-pitch-yaw of the IMU's axes in the body frame (R_BI); the driver turns every
    # sample into the body frame, so the estimator never sees the mounting.
    mounting_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def check(self) -> list[tuple[str, str]]:
        allowed = (115_200, 230_400, 460_800, 921_600)
        out = [] if self.baudrate in allowed else [("baudrate", f"must be one of {', '.join(map(str, allowed))}")]
        if len(self.mounting_rpy) != 3 or not all(-2 * math.pi <= a <= 2 * math.pi for a in self.mounting_rpy):
            out.append(("mounting_rpy", "needs 3 angles in [-2 pi, 2 pi] rad (roll, pitch, yaw of the IMU in B)"))
        return out


@dataclass
class SafetyConfig:
    motor_timeout: float = 0.02  # s without a reply from any drive -> every joint to damping
    imu_timeout: float = 0.02  # s without an IMU sample -> damping
    startup_timeout: float = 0.5  # s for every drive to answer "enter motor mode"
    max_missed_deadlines: int = 5  # slots missed and ticks overrun in a row -> damping
    deadline_slack: float = 1.0  # periods: a tick is late when it starts after its slot is over
    damping_kd: float = 1.0  # N m s/rad, joint side, legs in damping
    wheel_damping_kd: float = 0.2  # N m s/rad, wheels in damping (ODrive velocity gain)
    shutdown_damping: float = 0.5  # s of damping before exiting motor mode
    max_position_error: float = 0.5  # rad a leg's desired position may lead its measured one
    position_margin: float = 0.15  # rad a measured joint may pass its limit before it is a fault
    velocity_margin: float = 1.5  # measured speed above margin * limit is a fault
    # Drive-side timeouts: the drives' own stop when the host goes quiet (process killed, kernel
    # panic, cable). Not settable over CAN by these firmwares: program them into the drives with
    # their own tools (as encoder_rate_ms), to these values; the virtual robot emulates them.
    # ODrive (firmware 0.5.x): axis.config.enable_watchdog = True, axis.config.watchdog_timeout;
    # any frame to the axis feeds it; on expiry the axis goes idle with WATCHDOG_TIMER_EXPIRED
    # (0x800), which the heartbeat reports and start-up refuses until cleared.
    odrive_watchdog_timeout: float = 0.1  # s
    # Mini Cheetah (bgkatz/motorcontrol): CAN_TIMEOUT of its serial setup menu, in current-loop
    # cycles (40 kHz: 4000 for 0.1 s; 0 disables it); a command frame resets it; on expiry the
    # commands are zeroed (kp, kd, torque 0: limp, still in motor mode). null: a firmware without one.
    mini_cheetah_can_timeout: float | None = 0.1  # s

    def check(self) -> list[tuple[str, str]]:
        out = (_within("motor_timeout", self.motor_timeout, 0.0, 1.0, "s", lo_open=True)
               + _within("imu_timeout", self.imu_timeout, 0.0, 1.0, "s", lo_open=True)
               + _within("startup_timeout", self.startup_timeout, 0.0, 10.0, "s", lo_open=True)
               # Up to 10^6: timing-budget runs (app/hardware_bench.py) count misses without stopping.
               + _within("max_missed_deadlines", self.max_missed_deadlines, 1, 1_000_000, "periods")
               + _within("deadline_slack", self.deadline_slack, 0.0, 100.0, "periods", lo_open=True)
               + _within("damping_kd", self.damping_kd, 0.0, 20.0, "N m s/rad", lo_open=True)
               + _within("wheel_damping_kd", self.wheel_damping_kd, 0.0, 20.0, "N m s/rad", lo_open=True)
               + _within("shutdown_damping", self.shutdown_damping, 0.0, 10.0, "s", lo_open=True)
               + _within("max_position_error", self.max_position_error, 0.0, math.pi, "rad", lo_open=True)
               + _within("position_margin", self.position_margin, 0.0, 1.0, "rad", lo_open=True)
               + _within("velocity_margin", self.velocity_margin, 1.0, 10.0, "x the limit", lo_open=True))
        for k in ("odrive_watchdog_timeout", "mini_cheetah_can_timeout"):
            v = getattr(self, k)
            if v is not None and not (self.motor_timeout < v <= 1.0):
                out.append((k, "must be in (motor_timeout, 1] s: the host faults first, the drive stops soon"))
        return out


@dataclass
class VirtualSensors:
    """The scenario's `sensors:` keys the simulated robot behind the virtual bus has: its IMU."""

    imu: ImuNoise = field(default_factory=ImuNoise)


@dataclass
class VirtualConfig:
    """The simulated robot behind the virtual bus (`--bus virtual`)."""

    latency: float = 0.0003  # s from a command frame to its reply
    drop_rate: float = 0.0  # probability a reply (or encoder estimate) is lost
    position_noise: float = 0.0005  # rad, std of reported positions
    velocity_noise: float = 0.01  # rad/s
    torque_noise: float = 0.05  # N m
    # The simulated robot's plant: the scenario's `plant:` section, the same keys and defaults
    # (time_step, contact_model, discrete_contact_approximation, friction, tire_collision).
    plant: PlantConfig = field(default_factory=PlantConfig)
    # Its IMU's errors: the scenario's `sensors:` section (its IMU part: the drives report the encoders).
    sensors: VirtualSensors = field(default_factory=lambda: VirtualSensors())
    imu_rate_hz: float = 500.0  # the 3DM-GX5 streams up to 1 kHz
    encoder_rate_ms: int = 2  # ODrive cyclic Get_Encoder_Estimates period
    heartbeat_rate_ms: int = 100
    seed: int = 0
    # `--bus virtual` (the robot in its own process): the CAN links between the processes.
    # udp_multicast: python-can's msgpack-over-UDP, no privileges (hardware/virtual/virtual_link.py);
    # socketcan: a vcan device per bus (`ip link add dev vcan0 type vcan`), where the kernel has them.
    interface: Literal["udp_multicast", "socketcan"] = "udp_multicast"
    udp_group: str = "239.74.163.2"  # an administratively scoped IPv4 multicast group (239/8)
    vcan_channels: dict[str, str] = field(default_factory=dict)  # socketcan: bus -> device (default v<bus>)
    # SCHED_FIFO priority of the robot's process (0: normal). The real robot's physics never
    # falls behind; a simulated one that shares the cores with the controller does, and its late
    # replies look like silent drives. Below the loop's `realtime.fifo_priority`, when permitted.
    fifo_priority: int = 0

    def check(self) -> list[tuple[str, str]]:
        out = [] if 0.0 <= self.drop_rate < 1.0 else [("drop_rate", f"must be in [0, 1), got {self.drop_rate}")]
        return (out + _within("latency", self.latency, 0.0, 0.05, "s")
                + _within("position_noise", self.position_noise, 0.0, 0.1, "rad")
                + _within("velocity_noise", self.velocity_noise, 0.0, 10.0, "rad/s")
                + _within("torque_noise", self.torque_noise, 0.0, 10.0, "N m")
                + _within("imu_rate_hz", self.imu_rate_hz, 1.0, 4000.0, "Hz")
                + _within("encoder_rate_ms", self.encoder_rate_ms, 1, 100, "ms")
                + _within("heartbeat_rate_ms", self.heartbeat_rate_ms, 1, 1000, "ms")
                + _within("seed", self.seed, 0, 2**32 - 1, "")
                + _within("fifo_priority", self.fifo_priority, 0, 98, "(0: normal)")
                + ([] if self.udp_group.startswith("239.") and self.udp_group.count(".") == 3
                   else [("udp_group", "must be an IPv4 group in 239.0.0.0/8, e.g. 239.74.163.2")]))


MIN_REALTIME_RATE = 0.01  # a paced run at a hundredth of real time at the slowest

# The MPC beside the 500 Hz loop (thesis 5.5: 80 Hz in parallel with the WBIC): "process", a worker
# process; "thread", a thread (the GIL: see control/mpc_async.py); "sync", inside the loop's tick as
# in simulation.
MpcExecution = Literal["process", "thread", "sync"]


@dataclass
class InjectedFault:
    """One fault injected on purpose (hardware/robot/fault_injection.py); `--bus virtual` only."""

    kind: Literal["nan_command", "inf_command", "block_exception", "silent", "garbage", "bus_off", "host_gone"]
    t: float  # s, loop time at which it starts
    joint: str = ""  # nan_command / inf_command / silent: which joint ("imu" for silent)
    bus: str = ""  # garbage / bus_off: which bus

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not (math.isfinite(self.t) and self.t >= 0.0):
            out.append(("t", "must be a finite time >= 0 s"))
        if self.kind in ("nan_command", "inf_command", "silent") and not self.joint:
            out.append(("joint", f"{self.kind} needs the joint it hits"))
        if self.kind in ("garbage", "bus_off") and not self.bus:
            out.append(("bus", f"{self.kind} needs the bus it hits"))
        return out


@dataclass
class HardwareConfig:
    robot: str  # folder under models/
    buses: dict[str, BusConfig]
    joints: list[JointConfig]  # 16, in the order of RobotModel.joint_names
    loop_rate_hz: float = 500.0
    realtime_rate: float = 1.0  # Simulator target realtime rate (0: as fast as possible, tests only)
    host_id: int = 0  # CAN id the Mini Cheetah controllers reply to
    motor_ranges: RangesConfig = field(default_factory=RangesConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    virtual: VirtualConfig = field(default_factory=VirtualConfig)
    # User commands of a bounded run (scenario timeline format); none: stand up and hold.
    commands: list[CommandEntry] = field(default_factory=list)
    realtime: RealtimeConfig = field(default_factory=RealtimeConfig)  # scheduling of the loop (robot only)
    # Faults injected on purpose (virtual bus only), e.g. [{kind: nan_command, t: 1.0, joint: FR_knee}].
    faults: list[InjectedFault] = field(default_factory=list)
    # The driving-stepping controller of Figure 5.1 (planner, footstep planner, MPC, WBIC, wheel
    # controller) behind the arbiter; false: stand/hold and the estimators only.
    locomotion: bool = False
    mpc_execution: MpcExecution = "process"
    # The scenario's sections, the same keys: `controller:` layered over models/<robot>/controller.yaml
    # (hardware/loading.py, as a scenario's), `estimator:` the variant and the shadow.
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    estimator: EstimatorChoice = field(default_factory=EstimatorChoice)

    def check(self) -> list[tuple[str, str]]:
        out = (check_timeline(self.commands)
               + _within("loop_rate_hz", self.loop_rate_hz, 50.0, 2000.0, "Hz")
               # 0 or 0.01x at least: a rate of 1e-12 paced the loop to a tick per 60 years.
               + ([] if self.realtime_rate == 0.0 else _within("realtime_rate", self.realtime_rate, MIN_REALTIME_RATE,
                                                               10.0, "(or 0: unpaced, tests only)"))
               + _within("host_id", self.host_id, 0, 0x7FF, "(an 11-bit CAN id)"))
        names = {j.joint for j in self.joints}
        for k, f in enumerate(self.faults):
            if f.joint and f.joint not in names | ({"imu"} if f.kind == "silent" else set()):
                out.append((f"faults[{k}].joint", f"{f.joint!r} is not a joint of `joints`"))
            if f.bus and f.bus not in self.buses:
                out.append((f"faults[{k}].bus", f"{f.bus!r} is not a bus; buses: {', '.join(self.buses)}"))
        used: dict[str, dict[int, str]] = {name: {} for name in self.buses}
        for i, j in enumerate(self.joints):
            key = f"joints[{i}]"
            if j.bus not in self.buses:
                out.append((f"{key}.bus", f"{j.bus!r} is not a bus; buses: {', '.join(self.buses)}"))
                continue
            owners = {arb: j.joint for arb in j.arbitration_ids()}
            if j.driver == "mini_cheetah":
                owners.setdefault(self.host_id, "host (motor replies)")
            for arb, owner in sorted(owners.items()):
                other = used[j.bus].setdefault(arb, owner)
                if other != owner:
                    out.append((f"{key}.id", f"frame id 0x{arb:03X} on bus {j.bus} is also used by {other}"))
                    break
        return out

    def ranges_of(self, joint: JointConfig) -> MotorRanges:
        return (joint.ranges or self.motor_ranges).ranges()


@dataclass
class RunTimeline:
    """`hybrid-drake hardware CONFIG --commands FILE`: a run's user commands (and the controller
    they need) kept apart from the robot's configuration. Each section it has replaces the config's;
    `controller:` is layered over the robot's controller.yaml as the config's is (hardware/loading.py)."""

    commands: list[CommandEntry]
    locomotion: bool | None = None
    mpc_execution: MpcExecution | None = None
    controller: ControllerConfig | None = None
    estimator: EstimatorChoice | None = None

    def check(self) -> list[tuple[str, str]]:
        return check_timeline(self.commands)
