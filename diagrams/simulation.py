"""The simulation diagram: plant, terrain, pushes, sensors, the controller, logging, Meshcat.

`build_simulation` is one straight sequence of small add_* steps, each taking the builder
and its own part of the scenario. The controller only sees the sensor ports; ground truth
is logged beside them for evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from pydrake.geometry import (
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
)
from pydrake.multibody.plant import (
    MultibodyPlant,
)
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort

from hybrid_drake.config.controller_config import ControllerConfig
from hybrid_drake.config.scenario import Scenario, SensorFault
from hybrid_drake.diagrams.controller import ControllerParts, build_controller
from hybrid_drake.diagrams.signal_log import SignalLog
from hybrid_drake.model.robot_interface import ROBOT_INPUTS, ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.command_source import add_command_timeline
from hybrid_drake.sim.contact_monitor import ContactMonitor
from hybrid_drake.sim.disturbances import Pushes
from hybrid_drake.sim.drive_gains import DriveGains
from hybrid_drake.sim.plant import (
    add_obstacles,
    add_plant,
    add_sensors,
    check_actuator_order,
    joint_state_indices,
    set_friction,
    set_joint_gains,
)
from hybrid_drake.sim.sensor_faults import SensorFaultInjector
from hybrid_drake.sim.terrain_sensor import TerrainSensor

# add_extras(builder, controller diagram, plant, robot instance): observers added before the build
AddExtras = Callable[[DiagramBuilder, Diagram, MultibodyPlant, ModelInstanceIndex], None]
CONTACT_PERIOD = 0.005  # s; 200 Hz resolves lift-offs for the swing count
LOG_PERIOD = 0.002  # s; the signal log samples at the estimator/WBIC rate


@dataclass
class Simulation:
    diagram: Diagram
    plant: MultibodyPlant
    robot_instance: ModelInstanceIndex
    controller: ControllerParts
    log: SignalLog  # every logged signal, one logger (signal_log.py)
    meshcat: Meshcat | None = None
    visualizer: MeshcatVisualizer | None = None
    robot_ports: dict = field(default_factory=dict)


def add_sensor_faults(builder: DiagramBuilder, sensors: dict, faults: list[SensorFault]) -> dict:
    """Puts a fault injector behind every sensor port the scenario fails; returns the ports the controller reads."""
    out = dict(sensors)
    for port in sorted({f.port for f in faults}):
        mine = [f for f in faults if f.port == port]
        injector = builder.AddNamedSystem(f"fault_{port}", SensorFaultInjector(sensors[port].size(), mine))
        builder.Connect(sensors[port], injector.get_input_port())
        out[port] = injector.get_output_port()
    return out


def build_simulation(scenario: Scenario, robot: RobotModel, cfg: ControllerConfig, *,
                     meshcat: Meshcat | None = None, log_period: float = LOG_PERIOD,
                     command_source: Callable[[DiagramBuilder], OutputPort] | None = None,
                     estimators: bool = True,
                     push_source: Callable[[DiagramBuilder, MultibodyPlant], OutputPort] | None = None,
                     add_extras: AddExtras | None = None,
                     ) -> Simulation:
    """The whole simulation. `command_source(builder)` adds the user input and returns its
    `user_command` port; by default the scenario's timeline. `push_source(builder, plant)` returns
    a wrench port (torque, force in G, 6) added to the scenario's pushes on the body (logged as
    `push_wrench`). `add_extras(builder, controller, plant, instance)` adds observers (markers) before the
    build. `estimators=False` builds the controller without its state estimator (and logs none)."""
    builder = DiagramBuilder()
    plant, scene_graph, instance = add_plant(builder, scenario.plant, robot)
    add_obstacles(plant, scenario.terrain, scenario.plant.friction)
    plant_kp, plant_kd = set_joint_gains(plant, robot, cfg)
    plant.Finalize()
    set_friction(plant, scene_graph, scenario.plant.friction)
    check_actuator_order(plant, instance, robot)

    sensors = add_sensors(builder, plant, robot, 1.0 / cfg.rates.estimator_hz, scenario.seed, scenario.sensors)
    extra_push = push_source(builder, plant) if push_source is not None else None
    if scenario.disturbances or extra_push is not None:  # a Python system evaluated every plant step
        pushes = builder.AddNamedSystem("pushes", Pushes(plant.GetBodyByName(robot.params.base_link).index(),
                                                         scenario.disturbances, extra_input=extra_push is not None))
        builder.Connect(pushes.get_output_port(), plant.get_applied_spatial_force_input_port())
        if extra_push is not None:
            builder.Connect(extra_push, pushes.GetInputPort("extra_wrench"))

    sensors = add_sensor_faults(builder, sensors, scenario.sensor_faults)
    controller = build_controller(robot, cfg, estimators=estimators, shadow=scenario.estimator.shadow)
    builder.AddSystem(controller.diagram)
    for name in ROBOT_OUTPUTS:
        builder.Connect(sensors[name], controller.diagram.GetInputPort(name))
    if cfg.jump.trigger and controller.diagram.HasInputPort("terrain_profile"):  # the JumpTrigger's eyes (#12)
        terrain = builder.AddNamedSystem("terrain_sensor", TerrainSensor(
            cfg.jump, scenario.sensors.terrain, scene_graph, plant, instance, scenario.seed))
        builder.Connect(scene_graph.get_query_output_port(), terrain.GetInputPort("geometry_query"))
        builder.Connect(plant.get_state_output_port(instance), terrain.GetInputPort("robot_state"))
        builder.Connect(terrain.GetOutputPort("terrain_profile"), controller.diagram.GetInputPort("terrain_profile"))
    if command_source is None:
        user_command = add_command_timeline(builder, scenario.commands, scenario.duration)
    else:
        user_command = command_source(builder)
    builder.Connect(user_command, controller.diagram.GetInputPort("user_command"))
    # The drives apply the controller's per-frame gains through the plant's fixed actuator PD.
    q_index, v_index = joint_state_indices(plant, robot)
    drives = builder.AddNamedSystem("drive_gains", DriveGains(plant_kp, plant_kd, q_index, v_index,
                                                              plant.num_multibody_states()))
    builder.Connect(controller.diagram.GetOutputPort("joint_desired_state"),
                    drives.GetInputPort("joint_desired_state"))
    builder.Connect(controller.diagram.GetOutputPort("joint_gains"), drives.GetInputPort("joint_gains"))
    builder.Connect(plant.get_state_output_port(), drives.GetInputPort("plant_state"))
    builder.Connect(drives.GetOutputPort("plant_desired_state"), plant.get_desired_state_input_port(instance))
    builder.Connect(controller.diagram.GetOutputPort("joint_feedforward_torque"),
                    plant.get_actuation_input_port(instance))

    contacts = builder.AddNamedSystem("contact_monitor", ContactMonitor(plant, robot, CONTACT_PERIOD))
    builder.Connect(plant.get_contact_results_output_port(), contacts.get_input_port())
    log = SignalLog()
    log.add("state", plant.get_state_output_port(instance))
    log.add("net_actuation", plant.get_net_actuation_output_port(instance))
    log.add("contacts", contacts.get_output_port())
    log.add("user_command", user_command)
    log.add("modified_command", controller.diagram.GetOutputPort("modified_command"))
    for name in list(ROBOT_OUTPUTS) + list(ROBOT_INPUTS):
        log.add(name, sensors[name] if name in sensors else controller.diagram.GetOutputPort(name))
    for name in ("controller_mode", "faults", "contact_schedule"):
        log.add(name, controller.diagram.GetOutputPort(name))
    if controller.locomotion is not None:
        for name in ("body_plan", "feet_plan", "mpc_forces", "wbic_command"):
            log.add(name, controller.diagram.GetOutputPort(name))
        if controller.locomotion.assistant is not None:
            log.add("assistant", controller.diagram.GetOutputPort("assistant"))
    names = ("estimated_state", "estimated_state_shadow", "estimator_diagnostics", "estimator_diagnostics_shadow")
    for name in names if estimators else ():
        if name.endswith("_shadow") and controller.estimators.shadow is None:
            continue
        log.add(name, controller.diagram.GetOutputPort(name))
    if extra_push is not None:
        log.add("push_wrench", extra_push)
    log.build(builder, log_period)
    if add_extras is not None:
        add_extras(builder, controller.diagram, plant, instance)

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                                    MeshcatVisualizerParams(publish_period=1.0 / 30.0))
    diagram = builder.Build()
    diagram.set_name(f"simulation_{scenario.name}")
    return Simulation(diagram, plant, instance, controller, log, meshcat, visualizer, sensors)
