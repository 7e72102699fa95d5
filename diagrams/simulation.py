"""The simulation diagram: plant, terrain, pushes, sensors, the controller, logging, Meshcat.

`build_simulation` is one straight sequence of small add_* steps, each taking the builder
and its own part of the scenario. The controller only sees the sensor ports; ground truth
is logged beside them for evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from hybrid_drake.diagrams.controller import ControllerParts, build_controller
from pydrake.geometry import (
    Box,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    ProximityProperties,
    Role,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import LoadModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink
from pydrake.systems.sensors import Accelerometer, Gyroscope

from hybrid_drake import kinematics
from hybrid_drake.command_source import add_command_timeline
from hybrid_drake.contact_monitor import ContactMonitor
from hybrid_drake.controller_config import ControllerConfig
from hybrid_drake.disturbances import Pushes
from hybrid_drake.estimator_system import estimator_config
from hybrid_drake.robot_interface import ROBOT_INPUTS, ROBOT_OUTPUTS
from hybrid_drake.robot_model import RobotModel
from hybrid_drake.scenario import PlantConfig, Scenario, Terrain
from hybrid_drake.sensors import BodyPoseSelector, Imu, JointEncoders, WheelEncoders
from hybrid_drake.typed_yaml import ConfigError

GRAVITY = np.array([0.0, 0.0, -9.81])
CONTACT_PERIOD = 0.005  # s; 200 Hz resolves lift-offs for the swing count
WHEEL_PLL_BANDWIDTH = 100.0  # rad/s; the ODrive default (1000) is tuned for fine encoders


@dataclass
class Simulation:
    diagram: Diagram
    plant: MultibodyPlant
    robot_instance: ModelInstanceIndex
    controller: ControllerParts
    loggers: dict[str, VectorLogSink]
    meshcat: Meshcat | None = None
    visualizer: MeshcatVisualizer | None = None
    robot_ports: dict = field(default_factory=dict)


def add_plant(builder: DiagramBuilder, cfg: PlantConfig, robot: RobotModel) -> tuple[MultibodyPlant, SceneGraph,
                                                                                      ModelInstanceIndex]:
    """Discrete MultibodyPlant (SAP family, so actuator PD gains act) with the robot's scene."""
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=cfg.time_step, contact_model=cfg.contact_model,
                             discrete_contact_approximation=cfg.discrete_contact_approximation),
        builder)
    parser = Parser(plant)
    parser.package_map().Add(robot.name, str(robot.folder))
    ProcessModelDirectives(LoadModelDirectives(str(robot.scene_path)), plant, parser)
    return plant, scene_graph, plant.GetModelInstanceByName(robot.name)


def set_friction(plant: MultibodyPlant, scene_graph: SceneGraph, mu: float) -> None:
    """Every collision geometry gets Coulomb friction mu (the URDF says nothing about it)."""
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    for gid in inspector.GetAllGeometryIds(Role.kProximity):
        props = ProximityProperties(inspector.GetProximityProperties(gid))
        if props.HasProperty("material", "coulomb_friction"):
            props.UpdateProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
        else:
            props.AddProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
        scene_graph.AssignRole(source, gid, props, RoleAssign.kReplace)


def add_obstacles(plant: MultibodyPlant, terrain: Terrain, mu: float) -> None:
    """Static boxes welded to the world."""
    for i, ob in enumerate(terrain.obstacles):
        X = RigidTransform(RollPitchYaw(ob.rpy), ob.center)
        shape = Box(*ob.size)
        plant.RegisterCollisionGeometry(plant.world_body(), X, shape, f"obstacle_{i}", CoulombFriction(mu, mu))
        plant.RegisterVisualGeometry(plant.world_body(), X, shape, f"obstacle_{i}_visual",
                                     np.array([0.8, 0.45, 0.2, 1.0]))


def set_joint_gains(plant: MultibodyPlant, robot: RobotModel, cfg: ControllerConfig) -> None:
    """Joint PD of the motor drivers as Drake actuator PD gains (wheels: velocity loop only)."""
    for i, name in enumerate(robot.joint_names):
        actuator = plant.GetJointActuatorByName(f"{name}_motor")
        j = i % 4
        if j < 3:
            gains = PdControllerGains(p=cfg.gains.kp_leg[j], d=cfg.gains.kd_leg[j])
        else:
            gains = PdControllerGains(p=0.0, d=cfg.gains.kd_wheel)
        actuator.set_controller_gains(gains)


def check_actuator_order(plant: MultibodyPlant, instance: ModelInstanceIndex, robot: RobotModel) -> None:
    """The plant's actuator order must be robot.joint_names (the command port layout)."""
    names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(instance)]
    if names != robot.joint_names:
        raise ConfigError(robot.urdf_path, "transmission", f"actuators must be ordered {robot.joint_names}")


def add_sensors(builder: DiagramBuilder, plant: MultibodyPlant, robot: RobotModel, period: float, seed: int) -> dict:
    """IMU, leg joint encoders and wheel Hall encoders; returns {port name: OutputPort}."""
    body = plant.GetBodyByName(robot.params.imu_frame)
    gyro = builder.AddNamedSystem("gyroscope", Gyroscope(body, RigidTransform()))
    accel = builder.AddNamedSystem("accelerometer", Accelerometer(body, RigidTransform(), GRAVITY))
    for sensor in (gyro, accel):
        builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
        builder.Connect(plant.get_body_spatial_velocities_output_port(), sensor.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(), accel.get_body_accelerations_input_port())
    imu = builder.AddNamedSystem("imu", Imu(period, seed))
    builder.Connect(gyro.get_measurement_output_port(), imu.GetInputPort("angular_velocity"))
    builder.Connect(accel.get_measurement_output_port(), imu.GetInputPort("linear_acceleration"))
    selector = builder.AddNamedSystem("imu_pose", BodyPoseSelector(plant, body.index()))
    builder.Connect(plant.get_body_poses_output_port(), selector.get_input_port())
    builder.Connect(selector.get_output_port(), imu.GetInputPort("X_WB"))

    nq = plant.num_positions()
    nx = nq + plant.num_velocities()
    legs = [plant.GetJointByName(n) for n in robot.leg_joint_names]
    wheels = [plant.GetJointByName(n) for n in robot.wheel_joint_names]
    enc = builder.AddNamedSystem("joint_encoders", JointEncoders(
        period, [j.position_start() for j in legs], [nq + j.velocity_start() for j in legs], nx, seed))
    hall = builder.AddNamedSystem("wheel_encoders", WheelEncoders(
        period, [j.position_start() for j in wheels], nx, robot.params.hall_pulses_per_rev, WHEEL_PLL_BANDWIDTH))
    for system in (enc, hall):
        builder.Connect(plant.get_state_output_port(), system.GetInputPort("plant_state"))
    ports = {}
    for system in (imu, enc, hall):
        for i in range(system.num_output_ports()):
            ports[system.get_output_port(i).get_name()] = system.get_output_port(i)
    assert set(ports) == set(ROBOT_OUTPUTS), ports.keys()
    return ports


def initial_state(plant: MultibodyPlant, context, robot: RobotModel) -> None:
    """Resting pose: legs folded, body level at the height where the wheels touch the ground."""
    rest = np.tile(robot.params.rest_pose, (4, 1))
    z = -kinematics.touchdown_point(robot.leg_geometry, rest)[:, 2].max() + 1e-4
    body = plant.GetBodyByName(robot.params.base_link)
    plant.SetFreeBodyPose(context, body, RigidTransform([0.0, 0.0, z]))
    for name, q in zip(robot.leg_joint_names, rest.ravel(), strict=True):
        plant.GetJointByName(name).set_angle(context, q)


def build_simulation(scenario: Scenario, robot: RobotModel, cfg: ControllerConfig, *,
                     meshcat: Meshcat | None = None, log_period: float = 0.002,
                     command_source: Callable[[DiagramBuilder], OutputPort] | None = None) -> Simulation:
    """The whole simulation. `command_source(builder)` adds the user input and returns its
    `user_command` port; by default the scenario's timeline."""
    builder = DiagramBuilder()
    plant, scene_graph, instance = add_plant(builder, scenario.plant, robot)
    add_obstacles(plant, scenario.terrain, scenario.plant.friction)
    set_joint_gains(plant, robot, cfg)
    plant.Finalize()
    set_friction(plant, scene_graph, scenario.plant.friction)
    check_actuator_order(plant, instance, robot)

    sensors = add_sensors(builder, plant, robot, 1.0 / cfg.rates.estimator_hz, scenario.seed)
    if scenario.disturbances:  # a Python system evaluated every plant step: only when needed
        pushes = builder.AddNamedSystem("pushes", Pushes(plant.GetBodyByName(robot.params.base_link).index(),
                                                         scenario.disturbances))
        builder.Connect(pushes.get_output_port(), plant.get_applied_spatial_force_input_port())

    controller = build_controller(robot, cfg, estimator_config(scenario.estimator.variant, scenario.estimator.overrides,
                                                               cfg.rates.estimator_hz))
    builder.AddSystem(controller.diagram)
    for name in ROBOT_OUTPUTS:
        builder.Connect(sensors[name], controller.diagram.GetInputPort(name))
    if command_source is None:
        user_command = add_command_timeline(builder, scenario.commands, scenario.duration)
    else:
        user_command = command_source(builder)
    builder.Connect(user_command, controller.diagram.GetInputPort("user_command"))
    builder.Connect(controller.diagram.GetOutputPort("joint_desired_state"),
                    plant.get_desired_state_input_port(instance))
    builder.Connect(controller.diagram.GetOutputPort("joint_feedforward_torque"),
                    plant.get_actuation_input_port(instance))

    contacts = builder.AddNamedSystem("contact_monitor", ContactMonitor(plant, robot, CONTACT_PERIOD))
    builder.Connect(plant.get_contact_results_output_port(), contacts.get_input_port())
    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(instance), builder, log_period),
        "net_actuation": LogVectorOutput(plant.get_net_actuation_output_port(instance), builder, log_period),
        "contacts": LogVectorOutput(contacts.get_output_port(), builder, log_period),
        "user_command": LogVectorOutput(user_command, builder, log_period),
        "modified_command": LogVectorOutput(controller.diagram.GetOutputPort("modified_command"), builder,
                                            log_period),
    }
    for name in list(ROBOT_OUTPUTS) + list(ROBOT_INPUTS):
        port = sensors[name] if name in sensors else controller.diagram.GetOutputPort(name)
        loggers[name] = LogVectorOutput(port, builder, log_period)
    for name in ("estimated_state", "estimated_state_shadow", "estimator_diagnostics", "estimator_diagnostics_shadow"):
        loggers[name] = LogVectorOutput(controller.diagram.GetOutputPort(name), builder, log_period)

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                                    MeshcatVisualizerParams(publish_period=1.0 / 30.0))
    diagram = builder.Build()
    diagram.set_name(f"simulation_{scenario.name}")
    return Simulation(diagram, plant, instance, controller, loggers, meshcat, visualizer, sensors)
