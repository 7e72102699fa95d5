"""A simulated robot on python-can's virtual bus: the Drake plant behind emulated drives.

The plant, its start pose and its IMU are the simulation diagram's (`hybrid_drake/sim/plant.py`:
add_plant, set_joint_gains, initial_state; the IMU of add_sensors). `EmulatedDrives`
(emulated_drives.py) stands where the drives' firmware would. The robot runs in its own
Simulator, advanced by whoever owns the clock.
"""

from __future__ import annotations

import time

import can
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hybrid_drake.config.sensors_config import SensorsConfig
from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.protocols.can_io import send_batch
from hybrid_drake.hardware.protocols.imu import SimulatedImu
from hybrid_drake.hardware.robot.drives import Drives
from hybrid_drake.hardware.virtual.emulated_drives import (  # noqa: F401 (the tests' names for the flags)
    AXIS_ERROR_ESTOP,
    AXIS_ERROR_WATCHDOG,
    DriveStates,
    EmulatedDrives,
)
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.sim.plant import (
    add_imu,
    add_plant,
    check_actuator_order,
    initial_state,
    set_friction,
    set_joint_gains,
)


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
        ctrl = cfg.controller  # the drives' gains: the controller's, as in simulation
        builder = DiagramBuilder()
        plant, scene_graph, instance = add_plant(builder, cfg.virtual.plant, robot)
        set_joint_gains(plant, robot, ctrl)
        plant.Finalize()
        set_friction(plant, scene_graph, cfg.virtual.plant.friction)
        check_actuator_order(plant, instance, robot)
        # Only the IMU: the drives report their own encoders (the simulation's joint and wheel
        # encoder systems would cost ~0.1 s of CPU per robot second for nothing).
        imu = add_imu(builder, plant, robot, 1.0 / cfg.virtual.imu_rate_hz, cfg.virtual.seed,
                          SensorsConfig(imu=cfg.virtual.sensors.imu))
        sensors = {imu.get_output_port(i).get_name(): imu.get_output_port(i) for i in range(imu.num_output_ports())}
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
        self._cpu_s, self._advanced_s = 0.0, 0.0  # thread CPU spent advancing, and robot time advanced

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
            t0, c0 = self.context.get_time(), time.thread_time()
            try:
                self.simulator.AdvanceTo(t)
            except BaseException:
                self._interrupted = True
                raise
            finally:
                self._cpu_s += time.thread_time() - c0
                self._advanced_s += self.context.get_time() - t0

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
        send_batch(self.buses[bus], list(frames), timeout=None)

    def summary(self) -> dict:
        """The run summary's `virtual` section."""
        s = self.drive_states()
        return {"replies": s.replies, "dropped": s.dropped, "received": s.received, "malformed": s.malformed,
                "base_xyz": self.base_position().round(4).tolist(),
                "advance_cpu_s_per_robot_s": round(self._cpu_s / max(self._advanced_s, 1e-9), 3),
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
