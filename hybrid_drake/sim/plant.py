"""Plant-side builders shared by the simulation diagram and the virtual-bus robot: the discrete
MultibodyPlant with the robot's scene, friction, obstacles, the drives' joint PD, the sensors
and the resting start pose. Each is one small step taking the builder and its own config.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, ProximityProperties, Role, RoleAssign, SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import LoadModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import Accelerometer, Gyroscope

from hybrid_drake.config.controller_config import ControllerConfig
from hybrid_drake.config.scenario import PlantConfig, Terrain
from hybrid_drake.config.sensors_config import SensorsConfig
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.model import kinematics
from hybrid_drake.model.constants import GRAVITY
from hybrid_drake.model.robot_interface import ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.sim.sensors import BodyPoseSelector, Imu, JointEncoders, WheelEncoders

GRAVITY_G = np.array([0.0, 0.0, -GRAVITY])
PLL_STABLE = 0.9  # bandwidth x period below which the discrete PLL (wheel_pll.py) converges


def add_plant(builder: DiagramBuilder, cfg: PlantConfig, robot: RobotModel) -> tuple[MultibodyPlant, SceneGraph,
                                                                                      ModelInstanceIndex]:
    """Discrete MultibodyPlant (SAP family, so actuator PD gains act) with the robot's scene."""
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=cfg.time_step, contact_model=cfg.contact_model,
                             discrete_contact_approximation=cfg.discrete_contact_approximation),
        builder)
    add_scene(plant, robot, cfg.tire_collision)
    return plant, scene_graph, plant.GetModelInstanceByName(robot.name)


def add_scene(plant: MultibodyPlant, robot: RobotModel, tire_collision: str) -> None:
    """The robot's scene (models/<robot>/scene.dmd.yaml) with the robot loaded from the URDF of
    its `tire_collision` geometry (params.yaml tire_collisions; identical but for the tires)."""
    parser = Parser(plant)
    parser.package_map().Add(robot.name, str(robot.folder))
    directives = LoadModelDirectives(str(robot.scene_path))
    urdf = robot.plant_urdf(tire_collision).name
    robots = [d.add_model for d in directives.directives if d.add_model and d.add_model.name == robot.name]
    if len(robots) != 1:
        raise ConfigError(robot.scene_path, "directives", f"must add the model {robot.name!r} once")
    robots[0].file = f"package://{robot.name}/{urdf}"
    ProcessModelDirectives(directives, plant, parser)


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


def set_joint_gains(plant: MultibodyPlant, robot: RobotModel,
                    cfg: ControllerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Joint PD of the motor drivers as Drake actuator PD gains; returns (Kp, Kd) per joint. Wheels:
    the ODrive velocity loop, D = kd_wheel and its integrator as the position gain on the integrated
    desired angle. Commanded gains other than these are applied through sim/drive_gains.py."""
    kp, kd = cfg.gains.per_joint(len(robot.legs))
    kp = [cfg.wheel.ki if i % 4 == 3 else g for i, g in enumerate(kp)]
    for name, p, d in zip(robot.joint_names, kp, kd, strict=True):
        plant.GetJointActuatorByName(f"{name}_motor").set_controller_gains(PdControllerGains(p=p, d=d))
    return np.array(kp), np.array(kd)


def joint_state_indices(plant: MultibodyPlant, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Indices of each joint's position and velocity (RobotModel.joint_names order) in the plant's state."""
    joints = [plant.GetJointByName(n) for n in robot.joint_names]
    nq = plant.num_positions()
    return np.array([j.position_start() for j in joints]), np.array([nq + j.velocity_start() for j in joints])


def check_actuator_order(plant: MultibodyPlant, instance: ModelInstanceIndex, robot: RobotModel) -> None:
    """The plant's actuator order must be robot.joint_names (the command port layout)."""
    names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(instance)]
    if names != robot.joint_names:
        raise ConfigError(robot.urdf_path, "transmission", f"actuators must be ordered {robot.joint_names}")


def add_imu(builder: DiagramBuilder, plant: MultibodyPlant, robot: RobotModel, period: float, seed: int,
            cfg: SensorsConfig) -> Imu:
    """The IMU: Drake's gyroscope and accelerometer on the IMU body, its pose, and `Imu` (cfg.imu's
    errors, sampled every `period` s). Also the virtual robot's only sensor (hardware/virtual/virtual_robot.py)."""
    body = plant.GetBodyByName(robot.params.imu_frame)
    gyro = builder.AddNamedSystem("gyroscope", Gyroscope(body, RigidTransform()))
    accel = builder.AddNamedSystem("accelerometer", Accelerometer(body, RigidTransform(), GRAVITY_G))
    for sensor in (gyro, accel):
        builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
        builder.Connect(plant.get_body_spatial_velocities_output_port(), sensor.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(), accel.get_body_accelerations_input_port())
    imu = builder.AddNamedSystem("imu", Imu(period, seed, cfg.imu))
    builder.Connect(gyro.get_measurement_output_port(), imu.GetInputPort("angular_velocity"))
    builder.Connect(accel.get_measurement_output_port(), imu.GetInputPort("linear_acceleration"))
    selector = builder.AddNamedSystem("imu_pose", BodyPoseSelector(plant, body.index()))
    builder.Connect(plant.get_body_poses_output_port(), selector.get_input_port())
    builder.Connect(selector.get_output_port(), imu.GetInputPort("X_WB"))
    return imu


def add_sensors(builder: DiagramBuilder, plant: MultibodyPlant, robot: RobotModel, period: float, seed: int,
                cfg: SensorsConfig) -> dict:
    """IMU, leg joint encoders and wheel Hall encoders with `cfg`'s errors, sampled every `period`
    s; returns {port name: OutputPort}."""
    bandwidth = cfg.wheel_encoders.pll_bandwidth
    if not bandwidth * period < PLL_STABLE:  # the figure is fine alone, not at this sample rate
        raise ConfigError(None, "sensors.wheel_encoders.pll_bandwidth",
                          f"{bandwidth:g} rad/s at a {period:g} s sample period diverges; "
                          f"needs bandwidth x period < {PLL_STABLE}")
    imu = add_imu(builder, plant, robot, period, seed, cfg)

    nq = plant.num_positions()
    nx = nq + plant.num_velocities()
    legs = [plant.GetJointByName(n) for n in robot.leg_joint_names]
    wheels = [plant.GetJointByName(n) for n in robot.wheel_joint_names]
    enc = builder.AddNamedSystem("joint_encoders", JointEncoders(
        period, [j.position_start() for j in legs], [nq + j.velocity_start() for j in legs], nx, seed,
        cfg.joint_encoders))
    hall = builder.AddNamedSystem("wheel_encoders", WheelEncoders(
        period, [j.position_start() for j in wheels], nx, robot.params.hall_pulses_per_rev, bandwidth))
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
