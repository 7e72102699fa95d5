"""Meshcat teleop: the user input of Figure 4.1 from sliders and buttons in the browser."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.scenario import BEHAVIORS
from hybrid_drake.planning.command_source import GAIT_NAMES, UserCommand

# slider name -> (UserCommand field, min, max, step)
SLIDERS = {
    "drive velocity x (m/s)": ("drive_vx", -3.0, 3.0, 0.05),
    "step velocity x (m/s)": ("step_vx", -1.5, 1.5, 0.05),
    "step velocity y (m/s)": ("step_vy", -1.0, 1.0, 0.05),
    "yaw rate (rad/s)": ("yaw_rate", -2.0, 2.0, 0.05),
    "height offset (m)": ("height_off", -0.10, 0.05, 0.005),
    "pitch offset (rad)": ("pitch_off", -0.3, 0.3, 0.01),
    "jump height (m)": ("jump_height", 0.0, 0.4, 0.01),
}
GAIT_SLIDER = "gait (" + ", ".join(f"{i}={g}" for i, g in enumerate(GAIT_NAMES)) + ")"
JUMP_BUTTON = "Jump"


class MeshcatTeleop(LeafSystem):
    """Samples the browser controls into a user command.

    Output ports:
      user_command (UserCommand layout), from discrete state updated at `period`.
    The browser is a device, like the joystick on the robot; what it said is copied into the
    Context on each tick, and the jump button's click count is kept there to detect presses.
    """

    def __init__(self, meshcat: Meshcat, initial: np.ndarray, period: float = 0.05):
        super().__init__()
        self._meshcat = meshcat
        init = UserCommand(np.array(initial, dtype=float))
        for name, (field, lo, hi, step) in SLIDERS.items():
            meshcat.AddSlider(name, lo, hi, step, float(np.clip(getattr(init, field), lo, hi)))
        meshcat.AddSlider(GAIT_SLIDER, 0, len(GAIT_NAMES) - 1, 1, float(init.gait))
        meshcat.AddButton(JUMP_BUTTON)
        state = self.DeclareDiscreteState(init[:])
        self._clicks = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("user_command", state)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        cmd = UserCommand(context.get_discrete_state(0).get_value().copy())
        for name, (field, _lo, _hi, _step) in SLIDERS.items():
            setattr(cmd, field, self._meshcat.GetSliderValue(name))
        cmd.gait = round(self._meshcat.GetSliderValue(GAIT_SLIDER))
        clicks = self._meshcat.GetButtonClicks(JUMP_BUTTON)
        if clicks > context.get_discrete_state(1).get_value()[0]:
            cmd.behavior = BEHAVIORS.index("jump")
            cmd.jump_time = context.get_time()
        state.set_value(0, cmd[:])
        state.set_value(1, [float(clicks)])


