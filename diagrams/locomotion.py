"""The locomotion controller of Figure 5.1 inside the controller diagram: trajectory and contact
planner -> footstep planner -> MPC -> WBIC -> wheel controller, reading `estimated_state` and the
sensors, writing the arbiter's `locomotion_*` inputs.

Event stages (multiples of Rates.event_stagger_s after each period's start), in data-flow order,
so a sample reaches the joint command within one 500 Hz period: STAGES below.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from hybrid_drake.config.controller_config import ControllerConfig
from hybrid_drake.control.mpc import FAULT_CAUSES as MPC_FAULTS
from hybrid_drake.control.mpc_system import Mpc
from hybrid_drake.control.wbic_system import FAULT_CAUSES as WBIC_FAULTS
from hybrid_drake.control.wbic_system import Wbic
from hybrid_drake.control.wheel_controller import WheelController
from hybrid_drake.model.input_bus import BusSignal, connect
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.driving_assistant import DrivingAssistant
from hybrid_drake.planning.footstep_system import FootstepPlanner
from hybrid_drake.planning.jump_trigger import JumpTrigger
from hybrid_drake.planning.trajectory_contact_system import TrajectoryContactPlanner

# The assistant sits between the estimator and the planner: both planners read its newest output.
Sensors = dict[str, OutputPort | BusSignal]  # the robot's sensor ports, by ROBOT_OUTPUTS name
STAGES = {"estimator": 1, "assistant": 1.5, "planner": 2, "footstep": 3, "mpc": 4, "hold": 5, "wbic": 5, "wheel": 6,
          "arbiter": 7}


@dataclass
class LocomotionParts:
    planner: TrajectoryContactPlanner
    footstep: FootstepPlanner
    mpc: Mpc
    wbic: Wbic
    wheel: WheelController
    assistant: DrivingAssistant | None = None  # 5.3; None with controller.assistant.enabled false
    jump_trigger: JumpTrigger | None = None  # issue #12: terrain-triggered jumps


def locomotion_faults() -> dict[str, tuple[str, ...]]:
    """The blocks of the locomotion controller that report faults, with their causes (for the arbiter)."""
    return {"mpc": tuple(MPC_FAULTS), "wbic": tuple(WBIC_FAULTS)}


def locomotion_gains(cfg: ControllerConfig) -> np.ndarray:
    """kp (16) then kd (16) for the drives while the locomotion controller runs: the WBIC's low leg
    gains (Cheetah-Software's), the wheels' velocity loop as in stand/hold."""
    legs = len(cfg.gains.per_joint()[0]) // 4
    kp = [*cfg.wbic.joint_kp, cfg.wheel.ki] * legs
    kd = [*cfg.wbic.joint_kd, cfg.gains.kd_wheel] * legs
    return np.array(kp + kd, dtype=float)


def add_locomotion(builder: DiagramBuilder, robot: RobotModel, cfg: ControllerConfig, sensors: Sensors,
                   modified_command: OutputPort, estimated_state: OutputPort, arbiter: LeafSystem,
                   mpc: LeafSystem | None = None) -> LocomotionParts:
    """Adds and wires the locomotion blocks; connects their command and faults to the arbiter.
    `mpc`: a block with Mpc's ports to use instead (the hardware's MpcAsync, control/mpc_async.py)."""
    d = cfg.rates.event_stagger_s
    n = cfg.mpc.horizon_steps
    planner = builder.AddNamedSystem("trajectory_contact_planner", TrajectoryContactPlanner(
        cfg.planner, n, robot.params.default_height, cfg.rates.planner_hz, offset_s=STAGES["planner"] * d,
        jump=cfg.jump))
    builder.Connect(modified_command, planner.GetInputPort("modified_command"))
    builder.Connect(estimated_state, planner.GetInputPort("estimated_state"))

    footstep = builder.AddNamedSystem("footstep_planner", FootstepPlanner(
        cfg.footstep, robot.leg_geometry, n, cfg.rates.wbic_hz, offset_s=STAGES["footstep"] * d,
        jump_target=cfg.jump.swing_target))
    builder.Connect(planner.GetOutputPort("body_plan"), footstep.GetInputPort("body_plan"))
    builder.Connect(estimated_state, footstep.GetInputPort("estimated_state"))
    connect(builder, sensors["leg_joint_position"], footstep.GetInputPort("leg_joint_position"))
    assistant = add_assistant(builder, robot, cfg, sensors, modified_command, estimated_state, planner, footstep)

    if mpc is None:
        mpc = Mpc(robot, cfg.mpc, cfg.rates.mpc_hz, offset_s=STAGES["mpc"] * d)
    mpc = builder.AddNamedSystem("mpc", mpc)
    builder.Connect(planner.GetOutputPort("body_plan"), mpc.GetInputPort("body_plan"))
    builder.Connect(footstep.GetOutputPort("feet_plan"), mpc.GetInputPort("feet_plan"))
    builder.Connect(estimated_state, mpc.GetInputPort("estimated_state"))
    builder.Connect(mpc.GetOutputPort("fault"), arbiter.GetInputPort("fault_mpc"))
    wbic = builder.AddNamedSystem("wbic", Wbic(robot, cfg.wbic, n, cfg.rates.wbic_hz, offset_s=STAGES["wbic"] * d))
    for port, source in (("body_plan", planner.GetOutputPort("body_plan")),
                         ("feet_plan", footstep.GetOutputPort("feet_plan")),
                         ("mpc_forces", mpc.GetOutputPort("mpc_forces")), ("estimated_state", estimated_state),
                         ("leg_joint_position", sensors["leg_joint_position"]),
                         ("leg_joint_velocity", sensors["leg_joint_velocity"]),
                         ("wheel_velocity", sensors["wheel_velocity"])):
        connect(builder, source, wbic.GetInputPort(port))
    builder.Connect(wbic.GetOutputPort("fault"), arbiter.GetInputPort("fault_wbic"))
    wheel = builder.AddNamedSystem("wheel_controller", WheelController(
        robot, n, cfg.rates.wbic_hz, offset_s=STAGES["wheel"] * d, integrator_limit=cfg.wheel.integrator_limit,
        damping_feedforward=cfg.wheel.feedforward, joint_gains=locomotion_gains(cfg)))
    for port, source in (("wbic_command", wbic.GetOutputPort("wbic_command")),
                         ("feet_plan", footstep.GetOutputPort("feet_plan")), ("estimated_state", estimated_state),
                         ("leg_joint_position", sensors["leg_joint_position"]),
                         ("wheel_position", sensors["wheel_position"])):
        connect(builder, source, wheel.GetInputPort(port))
    for port in ("joint_desired_state", "joint_feedforward_torque", "joint_gains"):
        builder.Connect(wheel.GetOutputPort(port), arbiter.GetInputPort(f"locomotion_{port}"))
    builder.Connect(planner.GetOutputPort("contact_schedule"), arbiter.GetInputPort("locomotion_contact_schedule"))
    trigger = add_jump_trigger(builder, cfg, estimated_state, planner)
    return LocomotionParts(planner, footstep, mpc, wbic, wheel, assistant, trigger)


def add_jump_trigger(builder: DiagramBuilder, cfg: ControllerConfig, estimated_state: OutputPort,
                     planner: LeafSystem) -> JumpTrigger:
    """The JumpTrigger (issue #12) into the planner's jump_request; its terrain_profile is the
    controller diagram's `terrain_profile` input (the simulated TerrainSensor; unconnected: no
    terrain-triggered jumps)."""
    trigger = builder.AddNamedSystem("jump_trigger", JumpTrigger(
        cfg.jump, cfg.rates.planner_hz, offset_s=STAGES["assistant"] * cfg.rates.event_stagger_s))
    builder.Connect(estimated_state, trigger.GetInputPort("estimated_state"))
    builder.ExportInput(trigger.GetInputPort("terrain_profile"), "terrain_profile")
    builder.Connect(trigger.GetOutputPort("jump_request"), planner.GetInputPort("jump_request"))
    return trigger


def add_assistant(builder: DiagramBuilder, robot: RobotModel, cfg: ControllerConfig, sensors: Sensors,
                  modified_command: OutputPort, estimated_state: OutputPort, planner: LeafSystem,
                  footstep: LeafSystem) -> DrivingAssistant | None:
    """The driving assistant (5.3) into both planners' optional inputs; none when it is off, so
    the planners run the plain gait (swing_height of the footstep config, no correction)."""
    if not cfg.assistant.enabled:
        return None
    assistant = builder.AddNamedSystem("driving_assistant", DrivingAssistant(
        cfg.assistant, cfg.planner, robot.leg_geometry, cfg.mpc.horizon_steps, cfg.rates.planner_hz,
        offset_s=STAGES["assistant"] * cfg.rates.event_stagger_s, plain_swing_height=cfg.footstep.swing_height))
    for port, source in (("estimated_state", estimated_state), ("leg_joint_position", sensors["leg_joint_position"]),
                         ("body_plan", planner.GetOutputPort("body_plan")), ("modified_command", modified_command)):
        connect(builder, source, assistant.GetInputPort(port))
    builder.Connect(assistant.GetOutputPort("assistant_gait"), planner.GetInputPort("assistant_gait"))
    builder.Connect(assistant.GetOutputPort("assistant_command"), footstep.GetInputPort("assistant_command"))
    return assistant
