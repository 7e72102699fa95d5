"""Finds models/, scenarios/ and sweeps/ from a checkout or from an installed wheel.

The folders install as packages (`hybrid_drake.models`, `hybrid_drake.scenarios`, ..., see
pyproject's package-dir), so importlib.resources finds them either way.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from hybrid_drake.config.strict_yaml import short_repr
from hybrid_drake.config.typed_yaml import ConfigError

SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")  # usable as a folder name


def models_dir() -> Path:
    return Path(str(resources.files("hybrid_drake.models")))


def scenarios_dir() -> Path:
    return Path(str(resources.files("hybrid_drake.scenarios")))


def sweeps_dir() -> Path:
    return Path(str(resources.files("hybrid_drake.sweeps")))


def robot_dir(robot: str, file: str | Path | None = None) -> Path:
    """The model folder of `robot`; a ConfigError (naming `file`, the config that names the robot)
    lists the robots there are."""
    have = sorted(p.name for p in models_dir().iterdir() if (p / "params.yaml").is_file())
    if not isinstance(robot, str) or not SAFE_NAME.fullmatch(robot):
        raise ConfigError(file, "robot", f"must be a model folder name, got {short_repr(robot)}; "
                                         f"available: {', '.join(have)}")
    path = models_dir() / robot
    if not (path / "params.yaml").is_file():
        raise ConfigError(file, "robot", f"no model folder {robot!r}; available: {', '.join(have)}")
    return path


def find_scenario(name_or_path: str | Path) -> Path:
    """A scenario path as given, or a bundled scenario by name (`drive_straight`)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    bundled = scenarios_dir() / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
    if bundled.is_file():
        return bundled
    raise ConfigError(path, "", "file not found")
