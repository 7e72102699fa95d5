"""`hybrid-drake compare`: every scenario run as it is (the base) and with `--variant` overrides,
and whether the variant keeps each scenario's result (issue 10, part 5).

The comparison (`compare_metrics`) is a pure function of two metrics.json dicts and the
`Criteria`; the runs reuse app/run.py's machinery in this process, one at a time, and time
the simulation alone in process CPU time (building the diagram and writing outputs excluded).
The first run of a process also pays one-time costs (lazy imports, first solves): with a short
`--set duration` the first base run's CPU reads high. A run that raises is that scenario's
result (outside, its traceback in <out>/<scenario>/<base|variant>/error.log), never the end.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, fields
from pathlib import Path

from hybrid_drake.app.outputs import RunFailedError, json_safe, staged_output, write_json
from hybrid_drake.app.run import advance, make_simulator, prepare, write_outputs
from hybrid_drake.config.resources import find_scenario, scenarios_dir
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.diagrams.simulation import build_simulation

REASON_CHARS = 300


@dataclass(frozen=True)
class Tolerance:
    """|variant - base| <= max(rel * |base|, floor): relative, with an absolute floor (in the
    metric's unit) below which a change means nothing (a standing robot's 5 cm of drift, a
    yaw-rate RMSE of 1e-3 rad/s while driving straight)."""

    rel: float
    floor: float

    def allowed(self, base: float) -> float:
        return max(self.rel * abs(base), self.floor)


@dataclass(frozen=True)
class Criteria:
    """What "keeps the result" means (issue 10 part 5: distance within 2 %, tracking RMSE within
    10 %; fell, swings and the expect verdict equal). The floors are this tool's choice:

    - distance 1 cm: the scenarios that stand or trot in place travel 4-9 cm of settling drift,
      where 2 % is a millimetre; 1 cm is far below any expect's distance bound.
    - velocity RMSE 5 mm/s, estimator velocity RMSE 5 mm/s: about half the smallest RMSE seen
      (stand 9-11 mm/s), the noise level of the sensors' velocity.
    - yaw-rate RMSE 5 mrad/s (0.3 deg/s): driving straight scores 0.6-1 mrad/s, pure noise.
    - estimator position RMSE 2 mm: the smallest RMSE seen (stand, sensor_dropout) is 2 mm.
    """

    distance_m: Tolerance = Tolerance(0.02, 0.01)
    velocity_tracking_rmse_mps: Tolerance = Tolerance(0.10, 0.005)
    yaw_rate_tracking_rmse_radps: Tolerance = Tolerance(0.10, 0.005)
    estimator_position_rmse_m: Tolerance = Tolerance(0.10, 0.002)
    estimator_velocity_rmse_mps: Tolerance = Tolerance(0.10, 0.005)


# Where each toleranced metric lives in metrics.json. The shadow estimator is left out: it is a
# diagnostic of the variant not selected, whose drift (metres in some scenarios) is not a result.
METRIC_PATHS: dict[str, tuple[str, ...]] = {
    "distance_m": ("distance_m",),
    "velocity_tracking_rmse_mps": ("velocity_tracking_rmse_mps",),
    "yaw_rate_tracking_rmse_radps": ("yaw_rate_tracking_rmse_radps",),
    "estimator_position_rmse_m": ("estimator", "position_rmse_m"),
    "estimator_velocity_rmse_mps": ("estimator", "velocity_rmse_mps"),
}
SHORT = {"distance_m": "distance", "velocity_tracking_rmse_mps": "v RMSE", "yaw_rate_tracking_rmse_radps":
         "yaw RMSE", "estimator_position_rmse_m": "est pos", "estimator_velocity_rmse_mps": "est vel"}


def _lookup(metrics: dict, path: tuple[str, ...]):
    node = metrics
    for key in path:
        if not isinstance(node, dict):
            return None
        node = node.get(key)
    return node


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def compare_metrics(base: dict, variant: dict, criteria: Criteria = Criteria()) -> dict:
    """Each criterion of two runs' metrics.json: {"within": bool, "checks": [...]}.

    A check is {name, base, variant, within} plus, for toleranced metrics, delta (variant - base),
    allowed and by ("rel" or "floor": which bound applied). A metric absent (null) in both runs
    is within; in one only, or not finite, is outside."""
    checks = []

    def equal(name: str, b, v) -> None:
        checks.append({"name": name, "base": b, "variant": v, "within": b == v})

    equal("fell", bool(base.get("fell")), bool(variant.get("fell")))
    equal("expect_passed", not base.get("expect_failures"), not variant.get("expect_failures"))
    sb, sv = base.get("swings") or {}, variant.get("swings") or {}
    equal("swings_total", sb.get("total"), sv.get("total"))
    equal("swings_per_leg", list(sb.get("per_leg") or []), list(sv.get("per_leg") or []))
    for f in fields(criteria):
        tol: Tolerance = getattr(criteria, f.name)
        b, v = _lookup(base, METRIC_PATHS[f.name]), _lookup(variant, METRIC_PATHS[f.name])
        check = {"name": f.name, "base": b, "variant": v}
        if b is None and v is None:
            check["within"] = True
        elif not (_finite(b) and _finite(v)):
            check["within"] = False
        else:
            allowed = tol.allowed(b)
            check.update(delta=v - b, allowed=allowed, by="rel" if tol.rel * abs(b) >= tol.floor else "floor",
                         within=abs(v - b) <= allowed)
        checks.append(check)
    return {"within": all(c["within"] for c in checks), "checks": checks}


def cpu_ms_per_sim_s(cpu_s: float, sim_s: float) -> float | None:
    return 1e3 * cpu_s / sim_s if sim_s > 0 else None


def run_one(scenario: Path, out: Path, overrides: list[str]) -> dict:
    """One run into `out` (metrics.json, log.npz; no plots or replay): {status, metrics, reason,
    cpu_s, sim_s}. status is ok or error (an exception in the run, its traceback in out/error.log)."""
    p = prepare(scenario, overrides)
    record = {"status": "ok", "metrics": None, "reason": None, "cpu_s": None, "sim_s": float(p.scenario.duration)}
    try:
        with staged_output(out) as stage:
            sim = build_simulation(p.scenario, p.robot, p.config, meshcat=None)
            simulator = make_simulator(sim, p.robot)
            cpu0 = time.process_time()
            wall = advance(simulator, p.scenario.duration, False, p.scenario.name)
            record["cpu_s"] = time.process_time() - cpu0
            record["metrics"], _ = write_outputs(stage, p, sim, simulator.get_context(), wall, overrides, plots=False)
    except RunFailedError as err:
        text = " ".join(str(err.cause).split())
        record.update(status="error", reason=f"{type(err.cause).__name__}: {text}"[:REASON_CHARS])
    gc.collect()  # the finished diagram's memory before the next one is built
    return record


def compare_scenario(scenario: Path, out: Path, common: list[str], variant: list[str],
                     criteria: Criteria = Criteria()) -> dict:
    """Base and variant runs of one scenario, and their comparison."""
    runs = {"base": run_one(scenario, out / "base", common), "variant": run_one(scenario, out / "variant",
                                                                                 common + variant)}
    entry = {"scenario": scenario.stem}
    for key, r in runs.items():
        entry[key] = {"status": r["status"], "reason": r["reason"], "sim_s": r["sim_s"],
                      "cpu_ms_per_sim_s": None if r["cpu_s"] is None else cpu_ms_per_sim_s(r["cpu_s"], r["sim_s"]),
                      "expect_failures": (r["metrics"] or {}).get("expect_failures")}
    cb, cv = entry["base"]["cpu_ms_per_sim_s"], entry["variant"]["cpu_ms_per_sim_s"]
    entry["cpu_ratio"] = cv / cb if cb and cv is not None else None
    if runs["base"]["status"] == "ok" and runs["variant"]["status"] == "ok":
        entry.update(compare_metrics(runs["base"]["metrics"], runs["variant"]["metrics"], criteria))
    else:
        entry.update(within=False, checks=[])
    return entry


def scenario_paths(names: list[str] | None) -> list[Path]:
    if not names:
        return sorted(scenarios_dir().glob("*.yaml"))
    return [find_scenario(n) for n in names]


def validate_inputs(paths: list[Path], common: list[str], variant: list[str]) -> None:
    """Every scenario loads with both override sets: bad input fails before any run (ConfigError)."""
    if not variant:
        raise ConfigError(None, "--variant", "give at least one KEY=VALUE to compare against the base")
    for path in paths:
        prepare(path, common)
        prepare(path, common + variant)


def _cell(check: dict) -> str:
    """A toleranced metric's change: percent of the base, or the absolute change where the floor applied."""
    if "delta" not in check:
        return "ok" if check["within"] else f"{check['base']} -> {check['variant']} !"
    d, b = check["delta"], check["base"]
    text = f"{100 * d / b:+.1f}%" if check["by"] == "rel" else f"{d:+.2g} (floor)"
    return text if check["within"] else f"{text} !"


def table_markdown(entries: list[dict], criteria: Criteria = Criteria()) -> str:
    """One line per scenario: each criterion's change ('!' = outside), CPU ms per sim s and ratio."""
    names = [f.name for f in fields(criteria)]
    head = ["scenario", "result", "fell", "swings", "expect", *(SHORT[n] for n in names), "CPU base", "CPU var",
            "ratio"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in entries:
        by = {c["name"]: c for c in e["checks"]}
        result = "within" if e["within"] else "OUTSIDE"
        if not by:
            why = "; ".join(f"{k}: {e[k]['reason']}" for k in ("base", "variant") if e[k]["status"] != "ok")
            cells = [f"error ({why})"] + [""] * (3 + len(names))
        else:
            sw = by["swings_total"]
            swings = f"{sw['base']}" if sw["within"] and by["swings_per_leg"]["within"] else (
                f"{by['swings_per_leg']['base']} -> {by['swings_per_leg']['variant']} !")
            cells = [_equal_cell(by["fell"]), swings, _equal_cell(by["expect_passed"], ("fail", "pass")),
                     *(_cell(by[n]) for n in names)]
        cpu = [_num(e["base"]["cpu_ms_per_sim_s"], ".0f"), _num(e["variant"]["cpu_ms_per_sim_s"], ".0f"),
               _num(e["cpu_ratio"], ".2f")]
        lines.append("| " + " | ".join([e["scenario"], result, *cells, *cpu]) + " |")
    return "\n".join(lines) + "\n"


def _equal_cell(check: dict, labels: tuple[str, str] = ("False", "True")) -> str:
    b, v = (labels[int(bool(x))] for x in (check["base"], check["variant"]))
    return b if check["within"] else f"{b} -> {v} !"


def _num(x: float | None, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def summary(entries: list[dict]) -> dict:
    ratios = [e["cpu_ratio"] for e in entries if e["cpu_ratio"] is not None]
    cpu = {k: sum(e[k]["cpu_ms_per_sim_s"] * e[k]["sim_s"] for e in entries if e[k]["cpu_ms_per_sim_s"])
           for k in ("base", "variant")}
    return {"scenarios": len(entries), "within": sum(e["within"] for e in entries),
            "outside": [e["scenario"] for e in entries if not e["within"]],
            "cpu_ratio_min": min(ratios, default=None), "cpu_ratio_max": max(ratios, default=None),
            "cpu_ratio_total": cpu["variant"] / cpu["base"] if cpu["base"] else None}


def render_markdown(result: dict, criteria: Criteria = Criteria()) -> str:
    """compare.md: the settings, the summary, the table, then the expect checks that differ."""
    s, entries = result["summary"], result["scenarios"]
    lines = [f"# hybrid-drake compare\n\nbase: `{' '.join(result['common']) or '(as is)'}`; variant: "
             f"`{' '.join(result['variant'])}`\n\n{s['within']} of {s['scenarios']} scenarios within the criteria; "
             f"CPU time of the simulation, variant / base: {_num(s['cpu_ratio_total'], '.2f')} over all "
             f"(per scenario {_num(s['cpu_ratio_min'], '.2f')}-{_num(s['cpu_ratio_max'], '.2f')}). '!' = outside; "
             "a change is in % of the base, or absolute (in the metric's unit) where the floor applied; "
             "CPU in ms per simulated second.\n", table_markdown(entries, criteria)]
    notes = [f"- {e['scenario']} ({k}): " + "; ".join(e[k]["expect_failures"]) for e in entries
             for k in ("base", "variant") if e[k].get("expect_failures")]
    notes += [f"- {e['scenario']} ({k}): run failed: {e[k]['reason']}" for e in entries for k in ("base", "variant")
              if e[k]["status"] != "ok"]
    if notes:
        lines.append("\nexpect checks failed, and failed runs:\n\n" + "\n".join(notes) + "\n")
    return "\n".join(lines)


def cli_compare(names: list[str] | None, common: list[str], variant: list[str], out: str | Path,
                progress: bool = True, criteria: Criteria = Criteria()) -> int:
    """Runs and compares, writes compare.json and compare.md into `out`; 0 all within, 1 some not.
    Bad input raises ConfigError (the CLI's exit 2) before any run."""
    paths = scenario_paths(names)
    validate_inputs(paths, common, variant)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(out, "--out", "is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, path in enumerate(paths, 1):
        entry = compare_scenario(path, out / path.stem, common, variant, criteria)
        entries.append(entry)
        if progress:
            print(f"[{k}/{len(paths)}] {path.stem}: {'within' if entry['within'] else 'OUTSIDE'} "
                  f"(CPU ratio {_num(entry['cpu_ratio'], '.2f')})", flush=True)
    result = {"common": common, "variant": variant, "criteria": {f.name: vars(getattr(criteria, f.name))
                                                                 for f in fields(criteria)},
              "summary": summary(entries), "scenarios": entries}
    write_json(out / "compare.json", json_safe(result))
    (out / "compare.md").write_text(render_markdown(result, criteria))
    table = table_markdown(entries, criteria)
    s = result["summary"]
    print(table, end="")
    print(f"{s['within']} of {s['scenarios']} within; outside: {', '.join(s['outside']) or 'none'}; "
          f"written to {out}/compare.json, compare.md")
    return 0 if not s["outside"] else 1
