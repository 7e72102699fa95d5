"""The controller diagram: one Diagram with the same ports in simulation and on hardware.

Inputs: `user_command` (planning.command_source.UserCommand) and every robot sensor port of
model.robot_interface.ROBOT_OUTPUTS. Outputs: the robot command ports of ROBOT_INPUTS, plus
`modified_command`, `estimated_state[_shadow]`, `estimator_diagnostics[_shadow]` (`_shadow`: unless
built without the shadow estimator),
`joint_gains` (kp 16, kd 16 the drives should use; the simulated drives apply them, the
RobotHardware puts them in every frame), `contact_schedule`, `controller_mode` and `faults` for logging.
Each input is wired straight to the blocks that read it (model/input_bus.py; no PassThrough, which
would cost Drake's per-step work of a system); one no block reads keeps its port all the same, so
the port set of simulation and hardware never changes.

Event offsets (Rates.event_stagger_s = d): sensors sample at 0, then every block at its stage of
diagrams/locomotion.py STAGES times d (estimator 1, planner 2, footstep 3, MPC 4, stand/hold and
WBIC 5, wheel controller 6, arbiter 7), so a sample reaches the joint command within one period.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from hybrid_drake.config.controller_config import ControllerConfig
from hybrid_drake.control.arbiter import CommandArbiter
from hybrid_drake.control.stand_hold import StandHold
from hybrid_drake.diagrams.locomotion import STAGES, LocomotionParts, add_locomotion, locomotion_faults
from hybrid_drake.estimation.state_estimator import FAULT_CAUSES as ESTIMATOR_FAULTS
from hybrid_drake.estimation.state_estimator import Estimators, add_estimators
from hybrid_drake.model.commands import USER_COMMAND_SIZE
from hybrid_drake.model.input_bus import InputBus, connect
from hybrid_drake.model.robot_interface import ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.input_modifier import InputModifier


@dataclass
class ControllerParts:
    diagram: Diagram
    input_modifier: InputModifier
    stand_hold: StandHold
    arbiter: CommandArbiter
    estimators: Estimators | None = None  # StateEstimator (4.3): selected variant + shadow
    locomotion: LocomotionParts | None = None  # planners, MPC, WBIC, wheel controller (5.1-5.6)


def build_controller(robot: RobotModel, cfg: ControllerConfig, *, estimators: bool = True,
                     locomotion: bool = True, shadow: bool = True, mpc: LeafSystem | None = None) -> ControllerParts:
    """Assembles the blocks of Figure 5.1 behind the fixed port set. `estimators=False` (benchmarks)
    leaves out the state estimator and with it the locomotion controller, which reads it;
    `locomotion=False` leaves the robot on stand/hold; `shadow=False` leaves out the second
    estimator and its `*_shadow` ports (`estimator.shadow` of a scenario or hardware config); `mpc`
    replaces the MPC block by one with its ports (the hardware's MpcAsync)."""
    builder = DiagramBuilder()
    d = cfg.rates.event_stagger_s
    bus = InputBus({**ROBOT_OUTPUTS, "user_command": USER_COMMAND_SIZE})  # the diagram's inputs
    inputs = bus.signals()
    sensors = {name: inputs[name] for name in ROBOT_OUTPUTS}

    modifier = builder.AddNamedSystem("input_modifier", InputModifier(cfg.input_modifier, cfg.rates.planner_hz))
    connect(builder, inputs["user_command"], modifier.GetInputPort("user_command"))
    builder.ExportOutput(modifier.GetOutputPort("modified_command"), "modified_command")

    hold = builder.AddNamedSystem("stand_hold", StandHold(robot, cfg.hold, cfg.rates.wbic_hz, cfg.wheel,
                                                          offset_s=STAGES["hold"] * d,
                                                          gains=cfg.gains))
    builder.Connect(modifier.GetOutputPort("modified_command"), hold.GetInputPort("modified_command"))
    connect(builder, sensors["leg_joint_position"], hold.GetInputPort("leg_joint_position"))
    connect(builder, sensors["wheel_position"], hold.GetInputPort("wheel_position"))

    locomotion = locomotion and estimators
    faults = {"state_estimator": ESTIMATOR_FAULTS, **(locomotion_faults() if locomotion else {})}
    arbiter = builder.AddNamedSystem("arbiter", CommandArbiter(
        robot, faults, cfg.rates.wbic_hz, STAGES["arbiter"] * d, cfg.hold.stand_up_duration, cfg.hold.handover_s))
    builder.Connect(modifier.GetOutputPort("modified_command"), arbiter.GetInputPort("modified_command"))
    for port in ("joint_desired_state", "joint_feedforward_torque", "contact_schedule", "joint_gains"):
        builder.Connect(hold.GetOutputPort(port), arbiter.GetInputPort(f"hold_{port}"))
    for port in ("leg_joint_position", "wheel_position"):
        connect(builder, sensors[port], arbiter.GetInputPort(port))
    for port in ("joint_desired_state", "joint_feedforward_torque", "joint_gains", "contact_schedule",
                 "controller_mode", "faults"):
        builder.ExportOutput(arbiter.GetOutputPort(port), port)

    # State estimator (4.3): the selected variant and the other beside it, on the same sensors, with
    # the contacts the active controller plans (Eq. 4.8/4.9 in closed loop). `estimators=False`
    # leaves them out (benchmarks only: nothing else reads estimated_state yet).
    parts = None
    if estimators:
        parts = add_estimators(builder, robot, cfg.estimator, sensors, arbiter.GetOutputPort("contact_schedule"),
                               rate_hz=cfg.rates.estimator_hz, offset_s=STAGES["estimator"] * d, shadow=shadow)
        builder.Connect(parts.selected.GetOutputPort("fault"), arbiter.GetInputPort("fault_state_estimator"))
        for suffix, system in (("", parts.selected), ("_shadow", parts.shadow)):
            if system is None:  # no shadow in this diagram
                continue
            builder.ExportOutput(system.GetOutputPort("estimated_state"), f"estimated_state{suffix}")
            builder.ExportOutput(system.GetOutputPort("estimator_diagnostics"), f"estimator_diagnostics{suffix}")
    loco = None
    if locomotion:
        loco = add_locomotion(builder, robot, cfg, sensors, modifier.GetOutputPort("modified_command"),
                              parts.selected.GetOutputPort("estimated_state"), arbiter, mpc)
        builder.ExportOutput(loco.planner.GetOutputPort("body_plan"), "body_plan")
        builder.ExportOutput(loco.footstep.GetOutputPort("feet_plan"), "feet_plan")
        builder.ExportOutput(loco.mpc.GetOutputPort("mpc_forces"), "mpc_forces")
        builder.ExportOutput(loco.wbic.GetOutputPort("wbic_command"), "wbic_command")
        if loco.assistant is not None:
            builder.ExportOutput(loco.assistant.GetOutputPort("assistant_log"), "assistant")
    bus.export(builder)
    diagram = builder.Build()
    diagram.set_name("controller")
    return ControllerParts(diagram, modifier, hold, arbiter, parts, loco)
