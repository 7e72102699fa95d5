"""Command layouts between blocks (contracts, like `estimated_state`): what a command source
publishes (`UserCommand`) and what the input modifier (5.1.1) hands the planners and the
controller (`ModifiedCommand`)."""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview

from hybrid_drake.config.scenario import GAIT_NAMES as SCENARIO_GAITS

GAIT_NAMES = list(SCENARIO_GAITS)

UserCommand = namedview(
    "UserCommand",
    [
        "behavior",  # index into scenario.BEHAVIORS (0 drive_step, 1 jump)
        "gait",  # index into GAIT_NAMES
        "gait_character",
        "drive_vx", "drive_vy",  # m/s, yaw frame (v_d^user)
        "step_vx", "step_vy",  # m/s, yaw frame (v_g^user)
        "yaw_rate",  # rad/s (v_y^user)
        "jump_height",  # m (h_J)
        "jump_time",  # s, time of the last jump request; -1 if none
        "roll_off", "pitch_off", "yaw_off",  # rad (theta_off^user)
        "height_off",  # m (h_off)
    ],
)
USER_COMMAND_SIZE = len(UserCommand.get_fields())


def default_command() -> np.ndarray:
    cmd = UserCommand(np.zeros(USER_COMMAND_SIZE))
    cmd.gait = GAIT_NAMES.index("stand")
    cmd.gait_character = 0.5  # d_g = 0: the gait table as it is (contact_planner.dynamic_character)
    cmd.jump_time = -1.0
    return cmd[:]


ModifiedCommand = namedview(
    "ModifiedCommand",
    [
        "a_drive_x", "a_drive_y", "a_step_x", "a_step_y", "a_yaw",  # filtered accelerations (Eq. 5.1)
        "v_drive_x", "v_drive_y", "v_step_x", "v_step_y", "v_yaw",  # filtered velocities (Eq. 5.2)
        "roll_off", "pitch_off", "yaw_off", "height_off",  # pose offsets (Eq. 5.4, 5.5)
        "roll_rate", "pitch_rate", "yaw_off_rate", "height_rate",  # pose offset rates
        # Passed through from the user command for the trajectory and contact planner (5.1.3):
        "gait",  # index into command_source.GAIT_NAMES
        "gait_character",  # scenario's gait_character in [0, 1] (contact_planner.dynamic_character maps it)
        "behavior",  # index into scenario.BEHAVIORS
        "jump_height",  # m, h_J of the last jump request (5.1.2)
        "jump_time",  # s, time of the last jump request; -1 if none
    ],
)
MODIFIED_COMMAND_SIZE = len(ModifiedCommand.get_fields())
