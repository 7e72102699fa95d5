"""The controller diagram: one Diagram with the same ports in simulation and on hardware.

Inputs: `user_command` (command_source.UserCommand) and every robot sensor port of
robot_interface.ROBOT_OUTPUTS. Outputs: the robot command ports of ROBOT_INPUTS.
Each sensor input enters through a PassThrough ("sensor bus"), so blocks that are not
built yet leave the port in place and the wiring of simulation and hardware never changes.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import PassThrough

from hybrid_drake.command_source import USER_COMMAND_SIZE
from hybrid_drake.controller_config import ControllerConfig
from hybrid_drake.estimator import EstimatorConfig
from hybrid_drake.estimator_system import Estimators, add_estimators
from hybrid_drake.input_modifier import InputModifier
from hybrid_drake.robot_interface import ROBOT_OUTPUTS
from hybrid_drake.robot_model import RobotModel
from hybrid_drake.stand_hold import StandHold


@dataclass
class ControllerParts:
    diagram: Diagram
    input_modifier: InputModifier
    stand_hold: StandHold
    estimators: Estimators | None = None  # StateEstimator (4.3): selected variant + shadow


def build_controller(robot: RobotModel, cfg: ControllerConfig,
                     estimator: EstimatorConfig | None = None) -> ControllerParts:
    """Assembles the blocks of Figure 5.1 that exist so far behind the fixed port set."""
    builder = DiagramBuilder()
    sensors = {}
    for name, size in ROBOT_OUTPUTS.items():
        bus = builder.AddNamedSystem(f"sensor_{name}", PassThrough(size))
        builder.ExportInput(bus.get_input_port(), name)
        sensors[name] = bus.get_output_port()
    user = builder.AddNamedSystem("user_command_in", PassThrough(USER_COMMAND_SIZE))
    builder.ExportInput(user.get_input_port(), "user_command")

    modifier = builder.AddNamedSystem("input_modifier", InputModifier(cfg.input_modifier, cfg.rates.planner_hz))
    builder.Connect(user.get_output_port(), modifier.GetInputPort("user_command"))

    hold = builder.AddNamedSystem("stand_hold", StandHold(robot, cfg.hold, cfg.rates.wbic_hz))
    builder.Connect(modifier.GetOutputPort("modified_command"), hold.GetInputPort("modified_command"))
    builder.Connect(sensors["leg_joint_position"], hold.GetInputPort("leg_joint_position"))

    builder.ExportOutput(hold.GetOutputPort("joint_desired_state"), "joint_desired_state")
    builder.ExportOutput(hold.GetOutputPort("joint_feedforward_torque"), "joint_feedforward_torque")
    builder.ExportOutput(modifier.GetOutputPort("modified_command"), "modified_command")

    # State estimator (4.3): the selected variant and the other beside it, on the same sensors.
    est_cfg = estimator or EstimatorConfig(rate_hz=cfg.rates.estimator_hz, output_lead_s=1.0 / cfg.rates.estimator_hz)
    estimators = add_estimators(builder, robot, est_cfg, sensors)
    for suffix, system in (("", estimators.selected), ("_shadow", estimators.shadow)):
        builder.ExportOutput(system.GetOutputPort("estimated_state"), f"estimated_state{suffix}")
        builder.ExportOutput(system.GetOutputPort("estimator_diagnostics"), f"estimator_diagnostics{suffix}")
    diagram = builder.Build()
    diagram.set_name("controller")
    return ControllerParts(diagram, modifier, hold, estimators)
