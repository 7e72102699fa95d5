"""The hardware config as the hardware run uses it: parsed (`config.py`), then checked against the
robot's model and the drives' field ranges (`JointLimits.from_config`)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from hybrid_drake.config.typed_yaml import load_file
from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.robot.safety import JointLimits
from hybrid_drake.model.robot_model import RobotModel


def load_hardware_config(path: str | Path) -> HardwareConfig:
    """Loads and validates hardware/<robot>.yaml (ConfigError on any problem)."""
    cfg = load_file(HardwareConfig, path)
    robot = RobotModel.load(cfg.robot)
    JointLimits.from_config(cfg, robot, str(path))  # joints, limits and drive ranges agree
    return cfg


def bundled_config_path(robot: str = "wheeled_mini_cheetah") -> Path:
    return Path(str(resources.files("hybrid_drake.hardware"))) / f"{robot}.yaml"
