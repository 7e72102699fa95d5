"""The runs of a sweep: parameter values, the `--set` overrides they become, and run ids.

Sample s draws its random parameters from its own generator, seeded by (sweep seed, s): raising
`samples` keeps the runs already planned, and the same seed always gives the same runs. A run id
hashes what decides a run's outcome (sweep name, scenario text, overrides), so a resumed sweep
recognises finished runs and a changed scenario or parameter is run again. The success criterion
is not part of it: it is judged from the metrics afterwards.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid_drake.config.scenario import load_scenario
from hybrid_drake.config.sweep_config import Parameter, Sweep
from hybrid_drake.config.typed_yaml import ConfigError


@dataclass
class RunSpec:
    run_id: str
    sample: int
    seed: int | None  # the scenario seed the run was given (None: the scenario's own)
    params: dict[str, float | str]
    overrides: list[str]

    def task(self, scenario_text: str, scenario_name: str, time_limit_s: float) -> dict:
        """What a worker needs (plain data: workers may be other machines without this checkout)."""
        return {"run_id": self.run_id, "overrides": self.overrides, "scenario_text": scenario_text,
                "scenario_file": scenario_name, "time_limit_s": time_limit_s}


def yaml_value(value: float | str | list) -> str:
    """A --set value that parses back (YAML 1.2) to exactly this value: JSON is YAML."""
    return json.dumps(value)


def _draw(p: Parameter, rng: np.random.Generator) -> float | str:
    if p.uniform is not None:
        return float(rng.uniform(*p.uniform))
    if p.normal is not None:
        return float(rng.normal(*p.normal))
    return str(p.choice[int(rng.integers(len(p.choice)))])


def _overrides(sweep: Sweep, params: dict[str, float | str], seed: int | None) -> list[str]:
    cfg = sweep.config
    out = list(cfg.set)
    for name, p in cfg.parameters.items():
        value = params[name]
        for t in p.set:
            if isinstance(value, str):
                out.append(f"{t.path}={yaml_value(value)}")
                continue
            v = t.scale * value + t.offset
            out.append(f"{t.path}={yaml_value([v * a for a in t.along] if t.along else v)}")
    for pl in cfg.planar:
        m, d = params[pl.magnitude], math.radians(params[pl.direction_deg])
        out.append(f"{pl.path}={yaml_value([m * math.cos(d), m * math.sin(d), 0.0])}")
    if seed is not None:
        out.append(f"seed={seed}")
    return out


def run_id(sweep_name: str, scenario_text: str, overrides: list[str]) -> str:
    blob = json.dumps({"sweep": sweep_name, "scenario": scenario_text, "set": overrides}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def plan_runs(sweep: Sweep) -> list[RunSpec]:
    """Every run of the sweep, grid points outermost, in a fixed order."""
    cfg = sweep.config
    text = sweep.scenario_path.read_text()
    grids = {n: p.grid for n, p in cfg.parameters.items() if p.grid is not None}
    runs = []
    for point in itertools.product(*grids.values()):
        for s in range(cfg.samples):
            rng = np.random.default_rng([cfg.seed, s])
            params: dict[str, float | str] = {}
            for name, p in cfg.parameters.items():
                params[name] = float(point[list(grids).index(name)]) if name in grids else _draw(p, rng)
            seed = int(np.random.SeedSequence([cfg.seed, s, 1]).generate_state(1)[0] % 2**31) \
                if cfg.seed_per_run else None
            overrides = _overrides(sweep, params, seed)
            runs.append(RunSpec(run_id(cfg.name, text, overrides), s, seed, params, overrides))
    return runs


def validate_runs(sweep: Sweep, runs: list[RunSpec]) -> None:
    """Loads every run's scenario (a few ms each) so that a bad value stops the sweep before it
    starts, as a ConfigError naming the sweep file and the run's parameters."""
    for spec in runs:
        try:
            load_scenario(sweep.scenario_path, spec.overrides)
        except ConfigError as err:
            shown = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in spec.params.items())
            raise ConfigError(sweep.file, f"run with {shown or 'no parameters'}",
                              f"scenario {Path(err.file).name}: {err.key}: {err.message}") from None
