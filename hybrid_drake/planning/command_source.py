"""The user input of Figure 4.1, played from the scenario's `commands` timeline.

Every command source (timeline, Meshcat teleop, hardware joystick) publishes the
`model.commands.UserCommand` layout on its `user_command` port.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from hybrid_drake.config.scenario import BEHAVIORS, CommandEntry
from hybrid_drake.model.commands import GAIT_NAMES, USER_COMMAND_SIZE, UserCommand, default_command


def _apply(cmd: UserCommand, e: CommandEntry) -> None:
    """Changes the keys entry `e` names."""
    if e.behavior is not None:
        cmd.behavior = BEHAVIORS.index(e.behavior)
        if e.behavior == "jump":
            cmd.jump_time = e.t
    if e.gait is not None:
        cmd.gait = GAIT_NAMES.index(e.gait)
    if e.gait_character is not None:
        cmd.gait_character = e.gait_character
    if e.drive_velocity is not None:
        cmd.drive_vx, cmd.drive_vy = e.drive_velocity
    if e.step_velocity is not None:
        cmd.step_vx, cmd.step_vy = e.step_velocity
    if e.yaw_rate is not None:
        cmd.yaw_rate = e.yaw_rate
    if e.jump_height is not None:
        cmd.jump_height = e.jump_height
    if e.pose_offset is not None:
        if e.pose_offset.rpy is not None:
            cmd.roll_off, cmd.pitch_off, cmd.yaw_off = e.pose_offset.rpy
        if e.pose_offset.height is not None:
            cmd.height_off = e.pose_offset.height


def _cumulative(entries: Sequence[CommandEntry]) -> np.ndarray:
    """Row k: the command after entries[0..k-1] (row 0 the default); one pass, O(n)."""
    rows = np.empty((len(entries) + 1, USER_COMMAND_SIZE))
    cmd = UserCommand(default_command())
    rows[0] = cmd[:]
    for k, e in enumerate(entries, start=1):
        _apply(cmd, e)
        rows[k] = cmd[:]
    return rows


def command_at(entries: Sequence[CommandEntry], t: float) -> np.ndarray:
    """The user command in force at time t: each entry with entry.t <= t changes the keys it names.
    Entries are in non-decreasing t (the scenario loader checks it)."""
    times = [e.t for e in entries]
    return _cumulative(entries[: bisect.bisect_right(times, t)])[-1].copy()


def timeline_trajectory(entries: Sequence[CommandEntry], duration: float) -> PiecewisePolynomial:
    """The timeline as a zero-order-hold trajectory: one sample per entry time (and t = 0).

    The cumulative commands are computed once and each sample time found by bisection, so
    this is O(n log n) in the number of entries."""
    entry_times = [e.t for e in entries]
    rows = _cumulative(entries)
    times = sorted({0.0, *(t for t in entry_times if t <= duration)})
    samples = rows[[bisect.bisect_right(entry_times, t) for t in times]].T
    times.append(max(duration, times[-1]) + 1.0)  # hold the last command past the end
    samples = np.concatenate([samples, samples[:, -1:]], axis=1)
    return PiecewisePolynomial.ZeroOrderHold(times, samples)


def add_command_timeline(builder: DiagramBuilder, entries: Sequence[CommandEntry], duration: float):
    """Adds the scenario's command timeline as a TrajectorySource; returns its `user_command` port.

    A C++ TrajectorySource of the zero-order-hold timeline: a pure function of time, so
    re-initialising a Simulator replays it, and it costs nothing per evaluation in Python.
    """
    source = builder.AddNamedSystem("command_timeline", TrajectorySource(timeline_trajectory(entries, duration)))
    return source.get_output_port()
