"""The hardware config as the hardware run uses it: parsed (`config.py`) the way a scenario is (its
`controller:` layered over the robot's controller.yaml, its `estimator:` choosing the variant: the
same functions, config/controller_config.py), then checked against the robot's model and the drives'
field ranges (`JointLimits.from_config`)."""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

from hybrid_drake.config.controller_config import choose_estimator, layer_controller
from hybrid_drake.config.typed_yaml import load_typed, read_yaml
from hybrid_drake.hardware.config import HardwareConfig, RunTimeline
from hybrid_drake.hardware.robot.safety import JointLimits
from hybrid_drake.model.robot_model import RobotModel


def load_hardware_config(path: str | Path) -> HardwareConfig:
    """Loads and validates hardware/<robot>.yaml (ConfigError naming the file and key on any problem)."""
    cfg = load_typed(HardwareConfig, layer_controller(read_yaml(path), path), path)
    cfg = dataclasses.replace(cfg, controller=choose_estimator(cfg.controller, cfg.estimator))
    robot = RobotModel.load(cfg.robot)
    # joints, limits and drive ranges agree
    JointLimits.from_config(cfg, robot, str(path), gains=cfg.controller.gains)
    return cfg


def with_timeline(cfg: HardwareConfig, path: str | Path) -> HardwareConfig:
    """`cfg` with the sections of the timeline file at `path` (RunTimeline) in place of its own."""
    data = read_yaml(path)
    if isinstance(data, dict) and data.get("controller") is not None and "robot" not in data:
        layered = layer_controller({**data, "robot": cfg.robot}, path)
        data = {k: v for k, v in layered.items() if k != "robot"}
    timeline = load_typed(RunTimeline, data, path)
    given = {f.name: getattr(timeline, f.name) for f in dataclasses.fields(timeline)
             if getattr(timeline, f.name) is not None}
    cfg = dataclasses.replace(cfg, **given)
    return dataclasses.replace(cfg, controller=choose_estimator(cfg.controller, cfg.estimator))


def bundled_config_path(robot: str = "wheeled_mini_cheetah") -> Path:
    return Path(str(resources.files("hybrid_drake.hardware"))) / f"{robot}.yaml"
