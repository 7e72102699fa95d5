"""A hand-driven session as a scenario: the commands and pushes given in the browser, read back
from the session's logs, written as a scenario YAML that `hybrid-drake run` replays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from hybrid_drake.config.scenario import BEHAVIORS, MAX_DURATION_S
from hybrid_drake.config.typed_yaml import read_yaml, set_override
from hybrid_drake.model.commands import GAIT_NAMES, USER_COMMAND_SIZE, UserCommand, default_command

RECORDED_YAML = "session.yaml"
DECIMALS = 4  # times and values: the teleop ticks at 0.05 s, the sliders step by 0.005 or more


def _num(x: float) -> float:
    return round(float(x), DECIMALS)


def _entry(t: float, before: UserCommand, cmd: UserCommand) -> dict:
    """The timeline entry that turns `before` into `cmd` at t: only the keys that changed."""
    e: dict = {"t": _num(t)}
    jumped = cmd.jump_time != before.jump_time and cmd.behavior == BEHAVIORS.index("jump")
    if cmd.behavior != before.behavior or jumped:
        e["behavior"] = BEHAVIORS[int(cmd.behavior)]  # a jump entry also sets jump_time = t
    if cmd.gait != before.gait:
        e["gait"] = GAIT_NAMES[int(round(cmd.gait))]
    for key, fields in (("gait_character", ("gait_character",)), ("drive_velocity", ("drive_vx", "drive_vy")),
                        ("step_velocity", ("step_vx", "step_vy")), ("yaw_rate", ("yaw_rate",)),
                        ("jump_height", ("jump_height",))):
        if any(getattr(cmd, f) != getattr(before, f) for f in fields):
            values = [_num(getattr(cmd, f)) for f in fields]
            e[key] = values[0] if len(values) == 1 else values
    rpy = ("roll_off", "pitch_off", "yaw_off")
    pose = {}
    if any(getattr(cmd, f) != getattr(before, f) for f in rpy):
        pose["rpy"] = [_num(getattr(cmd, f)) for f in rpy]
    if cmd.height_off != before.height_off:
        pose["height"] = _num(cmd.height_off)
    if pose:
        e["pose_offset"] = pose
    return e


def commands_from_log(t: np.ndarray, user_command: np.ndarray) -> list[dict]:
    """Timeline entries reproducing a logged user command (rows of UserCommand): one at t = 0
    stating every key, then one at each sample where the command changed, naming what changed."""
    if len(t) == 0:
        return []
    rows = np.asarray(user_command, dtype=float).reshape(-1, USER_COMMAND_SIZE)
    # Entry 0 from the default command so that it names every key the session set.
    entries = [_entry(0.0, UserCommand(default_command()), UserCommand(rows[0]))]
    entries[0].pop("behavior", None)
    entries[0]["behavior"] = BEHAVIORS[int(rows[0][0])]
    for k in np.flatnonzero(np.any(rows[1:] != rows[:-1], axis=1)) + 1:
        entries.append(_entry(t[k], UserCommand(rows[k - 1]), UserCommand(rows[k])))
    return entries


def pushes_from_log(t: np.ndarray, wrench: np.ndarray) -> list[dict]:
    """Disturbance entries for the runs of samples where the logged push (torque, force) was on."""
    out = []
    on = np.any(np.asarray(wrench) != 0.0, axis=1) if len(t) else np.zeros(0, bool)
    edges = np.flatnonzero(np.diff(np.r_[False, on, False].astype(int)))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        w = wrench[start]
        out.append({"start": _num(t[start]), "duration": _num(t[stop - 1] - t[start] + dt),
                    "force": [_num(x) for x in w[3:]], "torque": [_num(x) for x in w[:3]]})
    return out


def recorded_scenario(source: Path, overrides: list[str], name: str, duration: float,
                      logs: dict[str, np.ndarray]) -> dict:
    """The source scenario (with its --set overrides) whose timeline, pushes and duration are the session's.
    Its `expect` block is dropped: nothing was promised about a hand-driven run."""
    data = read_yaml(source) or {}
    for assignment in overrides:
        data = set_override(data, assignment, str(source))
    data = dict(data)
    data.pop("expect", None)
    data["name"] = name
    data["duration"] = _num(min(duration, MAX_DURATION_S))
    data["commands"] = commands_from_log(logs["t"], logs["user_command"])
    if "push_wrench" in logs:
        data["disturbances"] = list(data.get("disturbances") or []) + pushes_from_log(logs["t"], logs["push_wrench"])
    return data


def write_recorded_scenario(path: Path, data: dict) -> None:
    header = "# Recorded by `hybrid-drake view --record`: replay with `hybrid-drake run` on this file.\n"
    path.write_text(header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110))
