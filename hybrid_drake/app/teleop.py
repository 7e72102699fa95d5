"""Meshcat teleop: the user input of Figure 4.1 from sliders, buttons and keys in the browser.

The scenario's timeline plays first; whatever the person changes in the page overrides the
field it names from then on, and after the timeline's last entry only the page speaks. Both
reach the controller on the same `user_command` port, so it cannot tell them apart.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.scenario import BEHAVIORS, CommandEntry
from hybrid_drake.model.commands import GAIT_NAMES, UserCommand
from hybrid_drake.planning.command_source import command_at

# slider label -> (UserCommand field, min, max, step, decrement key, increment key)
SLIDERS = {
    "drive velocity x (m/s) [S/W]": ("drive_vx", -3.0, 3.0, 0.1, "KeyS", "KeyW"),
    "drive velocity y (m/s)": ("drive_vy", -1.0, 1.0, 0.05, "", ""),
    "step velocity x (m/s) [K/I]": ("step_vx", -1.5, 1.5, 0.05, "KeyK", "KeyI"),
    "step velocity y (m/s) [L/J]": ("step_vy", -1.0, 1.0, 0.05, "KeyL", "KeyJ"),
    "yaw rate (rad/s) [D/A]": ("yaw_rate", -2.0, 2.0, 0.1, "KeyD", "KeyA"),
    "gait character d_g (0 static..1 dynamic)": ("gait_character", 0.0, 1.0, 0.05, "", ""),
    "height offset (m) [F/R]": ("height_off", -0.10, 0.05, 0.005, "KeyF", "KeyR"),
    "roll offset (rad)": ("roll_off", -0.3, 0.3, 0.01, "", ""),
    "pitch offset (rad)": ("pitch_off", -0.3, 0.3, 0.01, "", ""),
    "yaw offset (rad)": ("yaw_off", -0.3, 0.3, 0.01, "", ""),
    "jump height (m)": ("jump_height", 0.0, 0.4, 0.01, "", ""),
}
GAIT_SLIDER = "gait [G] (" + ", ".join(f"{i}={g}" for i, g in enumerate(GAIT_NAMES)) + ")"
# button label -> keycode (JavaScript KeyboardEvent.code)
JUMP_BUTTON, PUSH_LEFT, PUSH_RIGHT, STOP_BUTTON, RESET_BUTTON = (
    "Jump [Space]", "Push left [Q]", "Push right [E]", "Stop [X]", "Reset [Backspace]")
BUTTONS = {JUMP_BUTTON: "Space", PUSH_LEFT: "KeyQ", PUSH_RIGHT: "KeyE", STOP_BUTTON: "KeyX",
           RESET_BUTTON: "Backspace"}
PUSH_FORCE_N = 60.0  # lateral, as scenarios/push_while_trotting.yaml
PUSH_DURATION_S = 0.1
_FIELDS = [f for f, *_ in SLIDERS.values()] + ["gait"]
_VELOCITIES = ("drive_vx", "drive_vy", "step_vx", "step_vy", "yaw_rate")


class MeshcatTeleop(LeafSystem):
    """Samples the browser controls into a user command and a push.

    Input ports:
      plant_state: the robot's plant state (quaternion first), read for its heading so a push is lateral.
    Output ports:
      user_command (UserCommand layout), from discrete state updated every `period`.
      push_wrench (6): torque then force on the body in G, N m and N, from discrete state.
    The browser is a device, like the joystick on the robot: what it says is copied into the
    Context on each tick, with the values last seen, so a change is told from a standing value.
    """

    def __init__(self, meshcat: Meshcat, entries: Sequence[CommandEntry], plant_state_size: int,
                 period: float = 0.05):
        super().__init__()
        self._meshcat, self._entries, self._period = meshcat, tuple(entries), period
        init = UserCommand(command_at(self._entries, 0.0))
        for name, (field, lo, hi, step, dec, inc) in SLIDERS.items():
            meshcat.AddSlider(name, lo, hi, step, float(np.clip(getattr(init, field), lo, hi)), dec, inc)
        meshcat.AddSlider(GAIT_SLIDER, 0, len(GAIT_NAMES) - 1, 1, float(init.gait), "", "KeyG")
        for name, key in BUTTONS.items():
            meshcat.AddButton(name, key)
        self.DeclareVectorInputPort("plant_state", plant_state_size)
        self._cmd = self.DeclareDiscreteState(init[:])
        self._timeline = self.DeclareDiscreteState(init[:])  # the timeline's command at the last tick
        self._sliders = self.DeclareDiscreteState(self._slider_values())  # the page's values at the last tick
        self._clicks = self.DeclareDiscreteState(len(BUTTONS))
        self._push = self.DeclareDiscreteState(7)  # wrench (6), then the time it ends
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("user_command", self._cmd)
        self.push_port = self.DeclareVectorOutputPort("push_wrench", 6, self._calc_push)

    def _slider_values(self) -> np.ndarray:
        names = list(SLIDERS) + [GAIT_SLIDER]
        return np.array([self._meshcat.GetSliderValue(n) for n in names])

    def _set_sliders(self, cmd: UserCommand) -> None:
        for name, (field, lo, hi, *_rest) in SLIDERS.items():
            self._meshcat.SetSliderValue(name, float(np.clip(getattr(cmd, field), lo, hi)))
        self._meshcat.SetSliderValue(GAIT_SLIDER, float(cmd.gait))

    def clicks(self) -> np.ndarray:
        return np.array([self._meshcat.GetButtonClicks(n) for n in BUTTONS], dtype=float)

    def reset(self, context: Context) -> None:
        """After the Context was reset: the page shows the scenario's start again, and clicks
        made before are not presses."""
        init = UserCommand(context.get_discrete_state(self._cmd).get_value().copy())
        self._set_sliders(init)
        context.SetDiscreteState(self._sliders, self._slider_values())
        context.SetDiscreteState(self._clicks, self.clicks())

    def _calc_push(self, context: Context, output) -> None:
        push = context.get_discrete_state(self._push).get_value()
        output.SetFromVector(push[:6] if context.get_time() < push[6] else np.zeros(6))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        # Sliders are written back from here so the page always shows the command in force.
        t = context.get_time()
        cmd = UserCommand(context.get_discrete_state(self._cmd).get_value().copy())
        timeline = command_at(self._entries, t)
        changed = timeline != context.get_discrete_state(self._timeline).get_value()
        cmd[changed] = timeline[changed]
        if np.any(changed):
            self._set_sliders(cmd)
        seen = context.get_discrete_state(self._sliders).get_value()
        now = self._slider_values()
        for k in np.flatnonzero(now != seen):
            setattr(cmd, _FIELDS[k], round(now[k]) if _FIELDS[k] == "gait" else now[k])
        presses = dict(zip(BUTTONS, self.clicks() > context.get_discrete_state(self._clicks).get_value(),
                           strict=True))
        if presses[JUMP_BUTTON]:
            cmd.behavior = BEHAVIORS.index("jump")
            cmd.jump_time = t
        if presses[STOP_BUTTON]:
            for field in _VELOCITIES:
                setattr(cmd, field, 0.0)
            self._set_sliders(cmd)
            now = self._slider_values()  # what we wrote is seen, not a person's edit
        push = context.get_discrete_state(self._push).get_value().copy()
        side = float(presses[PUSH_LEFT]) - float(presses[PUSH_RIGHT])
        if side:
            q = self.get_input_port(0).Eval(context)[:4]  # w, x, y, z
            yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
            push = np.r_[0.0, 0.0, 0.0, -np.sin(yaw) * side * PUSH_FORCE_N, np.cos(yaw) * side * PUSH_FORCE_N,
                         0.0, t + PUSH_DURATION_S]
        state.set_value(self._cmd, cmd[:])
        state.set_value(self._timeline, timeline)
        # `now`, not a second read: an edit arriving between two reads would count as seen and be lost.
        state.set_value(self._sliders, now)
        state.set_value(self._clicks, self.clicks())
        state.set_value(self._push, push)
