"""Finds models/, scenarios/ and sweeps/ from a checkout or from an installed wheel.

The folders install as packages (`hybrid_drake.models`, `hybrid_drake.scenarios`, ..., see
pyproject's package-dir), so importlib.resources finds them either way.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from hybrid_drake.config.typed_yaml import ConfigError


def models_dir() -> Path:
    return Path(str(resources.files("hybrid_drake.models")))


def scenarios_dir() -> Path:
    return Path(str(resources.files("hybrid_drake.scenarios")))


def sweeps_dir() -> Path:
    return Path(str(resources.files("hybrid_drake.sweeps")))


def robot_dir(robot: str) -> Path:
    """The model folder of `robot`; a ConfigError lists the robots there are."""
    path = models_dir() / robot
    if not (path / "params.yaml").is_file():
        have = sorted(p.name for p in models_dir().iterdir() if (p / "params.yaml").is_file())
        raise ConfigError(None, "robot", f"no model folder {robot!r}; available: {', '.join(have)}")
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
