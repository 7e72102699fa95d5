"""The sweep YAML of `hybrid-drake sweep` (issue 14) as typed dataclasses, loaded strictly.

A sweep names a base scenario, fixed `--set` overrides, and parameters: each a grid or a random
distribution whose value is written into scenario fields by `--set` paths. Grids form a
product; every grid point is run `samples` times with freshly drawn random parameters.
Loading is as strict as for scenarios: unknown keys, NaN, impossible ranges and references to
parameters that do not exist are ConfigErrors naming the file and the key.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from hybrid_drake.config.resources import find_scenario, sweeps_dir
from hybrid_drake.config.scenario import SAFE_NAME, Expect
from hybrid_drake.config.typed_yaml import ConfigError, load_typed, read_yaml

PARAM_NAME = re.compile(r"[a-z][a-z0-9_]{0,47}")  # a table column and a plot label
# Columns every run row has; a parameter of the same name would overwrite one.
RUN_COLUMNS = ("run_id", "sample", "seed", "status", "success", "reason", "run_wall_s")
MAX_RUNS = 100_000
MAX_SAMPLES = 100_000


@dataclass
class Target:
    """One scenario field a parameter writes: `scale * value + offset`, or that times `along`."""

    path: str  # a --set key: `plant.friction`, `terrain.obstacles[0].size[2]`
    scale: float = 1.0
    offset: float = 0.0
    along: list[float] | None = None  # write a vector: (scale * value + offset) * along

    def check(self) -> list[tuple[str, str]]:
        if self.along is not None and not 1 <= len(self.along) <= 16:
            return [("along", "needs 1 to 16 numbers")]
        return []


@dataclass
class Parameter:
    """Exactly one of grid, uniform, normal, choice."""

    grid: list[float] | None = None  # these values, in a product with the other grids
    uniform: list[float] | None = None  # [low, high], drawn per sample
    normal: list[float] | None = None  # [mean, standard deviation], drawn per sample
    choice: list[str] | None = None  # one of these strings, drawn per sample (e.g. a gait)
    set: list[Target] = field(default_factory=list)  # the fields it writes; none: used by `planar` only

    def kind(self) -> str:
        return next(k for k in ("grid", "uniform", "normal", "choice") if getattr(self, k) is not None)

    def check(self) -> list[tuple[str, str]]:
        given = [k for k in ("grid", "uniform", "normal", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            return [("", f"needs exactly one distribution of grid, uniform, normal, choice; got "
                         f"{', '.join(given) or 'none'}")]
        kind = given[0]
        if kind in ("uniform", "normal") and len(getattr(self, kind)) != 2:
            return [(kind, "needs two numbers")]
        if kind == "uniform" and not self.uniform[0] <= self.uniform[1]:
            return [("uniform", f"low must not exceed high, got {self.uniform}")]
        if kind == "normal" and not self.normal[1] >= 0.0:
            return [("normal", "the standard deviation must be >= 0")]
        if kind in ("grid", "choice") and not 1 <= len(getattr(self, kind)) <= 10_000:
            return [(kind, "needs 1 to 10000 values")]
        if kind == "choice" and any(t.scale != 1.0 or t.offset != 0.0 or t.along for t in self.set):
            return [("set", "a choice parameter writes its string as it is (no scale, offset, along)")]
        return []


@dataclass
class Planar:
    """A horizontal vector field written from a magnitude and a direction parameter."""

    path: str  # a 3-vector field, e.g. disturbances[0].force: [m cos d, m sin d, 0]
    magnitude: str  # parameter names
    direction_deg: str  # measured from +x towards +y


@dataclass
class PlotConfig:
    """One figure of the outputs; points coloured by `metric` (a table column)."""

    kind: Literal["polar", "map"]
    x: str  # polar: the direction parameter (degrees); map: the horizontal axis
    y: str  # polar: the radius parameter; map: the vertical axis
    metric: str = "success"


@dataclass
class SweepConfig:
    name: str
    scenario: str  # bundled scenario name, or a path relative to this file
    samples: int = 1  # draws per grid point
    seed: int = 0  # of the draws; the same seed gives the same runs
    seed_per_run: bool = True  # each sample runs with its own scenario seed (sensor noise)
    set: list[str] = field(default_factory=list)  # --set overrides of every run
    parameters: dict[str, Parameter] = field(default_factory=dict)
    planar: list[Planar] = field(default_factory=list)
    expect: Expect | None = None  # the success criterion; null: the scenario's own expect
    time_limit_s: float = 600.0  # wall clock of one run, process start included
    bins: dict[str, int] = field(default_factory=dict)  # success-rate bins of a numeric parameter (default 4)
    plots: list[PlotConfig] = field(default_factory=list)

    def check(self) -> list[tuple[str, str]]:
        out = []
        if not SAFE_NAME.fullmatch(self.name):
            out.append(("name", "must be 1-64 of A-Z a-z 0-9 _ . -, starting with a letter or digit"))
        if not 1 <= self.samples <= MAX_SAMPLES:
            out.append(("samples", f"must be in [1, {MAX_SAMPLES}]"))
        if not 0 <= self.seed <= 2**31 - 1:
            out.append(("seed", "must be in [0, 2**31 - 1]"))
        if not 0.0 < self.time_limit_s <= 86400.0:
            out.append(("time_limit_s", "must be in (0, 86400] s"))
        for name in self.parameters:
            if not PARAM_NAME.fullmatch(name) or name in RUN_COLUMNS:
                out.append((f"parameters.{name}", "a parameter name must be 1-48 of a-z 0-9 _, starting with a "
                                                  f"letter, and none of {', '.join(RUN_COLUMNS)}"))
        names = set(self.parameters)
        numeric = {n for n, p in self.parameters.items() if p.choice is None}
        for i, pl in enumerate(self.planar):
            for key in ("magnitude", "direction_deg"):
                if getattr(pl, key) not in numeric:
                    have = ", ".join(sorted(numeric)) or "none"
                    out.append((f"planar[{i}].{key}", f"must name a numeric parameter; have: {have}"))
        for key, n in self.bins.items():
            if key not in numeric:
                out.append((f"bins.{key}", "must name a numeric parameter"))
            elif not 1 <= n <= 100:
                out.append((f"bins.{key}", "must be in [1, 100]"))
        for i, pl in enumerate(self.plots):
            for key in ("x", "y"):
                if getattr(pl, key) not in names:
                    out.append((f"plots[{i}].{key}", f"must name a parameter; have: {', '.join(sorted(names))}"))
        used = {pl.magnitude for pl in self.planar} | {pl.direction_deg for pl in self.planar}
        for name, p in self.parameters.items():
            if not p.set and name not in used:
                out.append((f"parameters.{name}.set", "names no scenario field, and no `planar` uses it"))
        n_runs = self.samples * math.prod(len(p.grid) for p in self.parameters.values() if p.grid is not None)
        if n_runs > MAX_RUNS:
            out.append(("samples", f"the sweep would have {n_runs} runs; at most {MAX_RUNS}"))
        return out


@dataclass
class Sweep:
    config: SweepConfig
    file: Path  # the sweep file
    scenario_path: Path  # the base scenario file


def find_sweep(name_or_path: str | Path) -> Path:
    """A sweep path as given, or a bundled sweep by name (`push_recovery`)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    bundled = sweeps_dir() / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
    if bundled.is_file():
        return bundled
    raise ConfigError(path, "", "file not found")


def load_sweep(name_or_path: str | Path, samples: int | None = None) -> Sweep:
    """Reads and validates a sweep file (`samples` replaces its own); raises ConfigError."""
    path = find_sweep(name_or_path)
    data = read_yaml(path)
    if isinstance(data, dict) and samples is not None:
        data = {**data, "samples": samples}
    config = load_typed(SweepConfig, data, path)
    local = path.parent / config.scenario
    try:
        scenario = local if local.is_file() else find_scenario(config.scenario)
    except ConfigError:
        raise ConfigError(path, "scenario", f"no scenario {config.scenario!r} beside the sweep or bundled") from None
    return Sweep(config, path, scenario)
