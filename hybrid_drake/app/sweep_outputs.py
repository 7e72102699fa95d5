"""A sweep's outputs: the Parquet table, success rates with Wilson intervals per bin, plots.

Columns: run_id, sample, seed, status, success, reason, run_wall_s, one per parameter, and one
per metric with nested keys joined by dots (`estimator.position_rmse_m`, `jump.min_clearance_m`).
A list of numbers stays a list column; other lists (faults) are JSON text, since their rows
need not share one type.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hybrid_drake.config.sweep_config import SweepConfig

Z_95 = 1.959963984540054  # two-sided 95 % normal quantile
DEFAULT_BINS = 4


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; unlike the normal approximation it stays
    inside [0, 1] and is sensible at 0 or n successes of a few runs, which is what bins hold."""
    if n == 0:
        return (0.0, 1.0)
    p, z2 = successes / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def flatten(metrics: dict | None, prefix: str = "") -> dict:
    out: dict = {}
    for key, value in (metrics or {}).items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, f"{name}."))
        elif isinstance(value, list) and not all(_is_number(v) for v in value):
            out[name] = json.dumps(value)
        else:
            out[name] = value
    return out


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _column(values: list) -> pa.Array:
    """One typed column; a key that is a number in some rows and text in others becomes text."""
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, pa.bool_())
    if present and all(_is_number(v) for v in present):
        kind = pa.int64() if all(isinstance(v, int) for v in present) else pa.float64()
        return pa.array(values, kind)
    if present and all(isinstance(v, list) for v in present):
        return pa.array([None if v is None else [float(x) for x in v] for v in values], pa.list_(pa.float64()))
    return pa.array([None if v is None else v if isinstance(v, str) else json.dumps(v) for v in values], pa.string())


def build_rows(runs: list, records: dict[str, dict], cfg: SweepConfig, base_expect_used: bool) -> list[dict]:
    """One row per planned run that has a record (RunSpec and ledger record joined)."""
    from hybrid_drake.app.metrics import check_expect

    rows = []
    for spec in runs:
        rec = records.get(spec.run_id)
        if rec is None:
            continue
        metrics = rec.get("metrics")
        failures = None
        if rec["status"] == "ok":
            failures = metrics.get("expect_failures", []) if base_expect_used else check_expect(cfg.expect, metrics)
        reason = rec.get("reason") or ("; ".join(failures) if failures else "")
        rows.append({"run_id": spec.run_id, "sample": spec.sample, "seed": spec.seed, "status": rec["status"],
                     "success": rec["status"] == "ok" and not failures, "reason": reason,
                     "run_wall_s": rec.get("run_wall_s"), **spec.params, **flatten(metrics)})
    return rows


def write_table(rows: list[dict], path: Path) -> None:
    keys = list(dict.fromkeys(k for row in rows for k in row))
    table = pa.table({k: _column([row.get(k) for row in rows]) for k in keys})
    tmp = path.with_suffix(".parquet.partial")
    pq.write_table(table, tmp)
    tmp.replace(path)  # a reader never sees half a table


def _bins(cfg: SweepConfig, name: str, values: list) -> list[tuple[str, list[int]]]:
    """(label, row indices) per bin: each grid value or choice, else equal-width bins."""
    p = cfg.parameters[name]
    if p.grid is not None or p.choice is not None:
        levels = list(dict.fromkeys(p.grid if p.grid is not None else p.choice))
        return [(f"{lv:g}" if isinstance(lv, float) else str(lv), [i for i, v in enumerate(values) if v == lv])
                for lv in levels]
    x = np.asarray(values, float)
    n = cfg.bins.get(name, DEFAULT_BINS)
    lo, hi = (p.uniform if p.uniform is not None else (float(x.min()), float(x.max())))
    edges = np.linspace(lo, hi, n + 1) if hi > lo else np.array([lo, lo])
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    return [(f"[{edges[b]:.4g}, {edges[b + 1]:.4g}]", [int(i) for i in np.flatnonzero(which == b)])
            for b in range(len(edges) - 1)]


def _rate(success: list[bool]) -> dict:
    k, n = int(sum(success)), len(success)
    lo, hi = wilson_interval(k, n)
    return {"n": n, "successes": k, "rate": k / n if n else None, "ci95": [lo, hi]}


def summarize(rows: list[dict], cfg: SweepConfig) -> dict:
    """Overall success, and per parameter per bin, each with its Wilson 95 % interval."""
    ok = [bool(r["success"]) for r in rows]
    out = {"sweep": cfg.name, "runs": len(rows), "success": _rate(ok),
           "status": {s: sum(r["status"] == s for r in rows) for s in sorted({r["status"] for r in rows})},
           "by_parameter": {}}
    for name in cfg.parameters:
        values = [r[name] for r in rows]
        out["by_parameter"][name] = [{"bin": label, **_rate([ok[i] for i in idx])}
                                     for label, idx in _bins(cfg, name, values)] if rows else []
    return out


def save_plots(rows: list[dict], cfg: SweepConfig, summary: dict, out: Path) -> list[Path]:
    """success.png (rate per bin with its interval, per parameter) and the sweep's own plots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    names = list(cfg.parameters)
    if names and rows:
        fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
        for ax, name in zip(axes[0], names, strict=True):
            bins = [b for b in summary["by_parameter"][name] if b["n"]]
            x = np.arange(len(bins))
            rate = np.array([b["rate"] for b in bins])
            lo, hi = np.array([b["ci95"] for b in bins]).T if bins else (np.zeros(0), np.zeros(0))
            ax.errorbar(x, rate, yerr=[rate - lo, hi - rate], fmt="o", capsize=4)
            ax.set_xticks(x, [f"{b['bin']}\nn={b['n']}" for b in bins], fontsize=7)
            ax.set_ylim(-0.05, 1.05)
            ax.set_xlabel(name)
            ax.set_ylabel("success rate (95 % Wilson)")
            ax.grid(alpha=0.3)
        fig.suptitle(f"{cfg.name}: {summary['success']['successes']}/{summary['runs']} runs succeeded")
        fig.tight_layout()
        written.append(_save(fig, out / "success.png", plt))
    for plot in cfg.plots:
        written.append(_custom_plot(rows, plot, out / f"{plot.kind}_{plot.y}_{plot.x}.png", plt, cfg.name))
    return written


def _custom_plot(rows: list[dict], plot, path: Path, plt, title: str) -> Path:
    x = np.array([r[plot.x] for r in rows], float)
    y = np.array([r[plot.y] for r in rows], float)
    c = np.array([np.nan if r.get(plot.metric) is None else float(r[plot.metric]) for r in rows], float)
    polar = plot.kind == "polar"
    fig = plt.figure(figsize=(5.2, 4.6))
    ax = fig.add_subplot(projection="polar" if polar else None)
    xs = np.radians(x) if polar else x
    missing = np.isnan(c)
    if plot.metric == "success":
        for good, color, label in ((True, "tab:green", "success"), (False, "tab:red", "failed")):
            sel = (c == float(good)) & ~missing
            ax.scatter(xs[sel], y[sel], c=color, s=28, label=f"{label} ({int(sel.sum())})")
        ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.15), fontsize=8)
    else:
        if (~missing).any():
            sc = ax.scatter(xs[~missing], y[~missing], c=c[~missing], s=28, cmap="viridis")
            fig.colorbar(sc, ax=ax, label=plot.metric, shrink=0.8)
        if missing.any():  # a metric that is null until its feature lands, or a failed run
            ax.scatter(xs[missing], y[missing], marker="x", c="grey", s=20, label=f"no {plot.metric}")
            ax.legend(fontsize=8)
    if not polar:
        ax.set_xlabel(plot.x)
        ax.set_ylabel(plot.y)
        ax.grid(alpha=0.3)
    axes = f"radius {plot.y}, angle {plot.x}" if polar else f"{plot.y} over {plot.x}"
    ax.set_title(f"{title}: {plot.metric}\n({axes})", fontsize=9)
    fig.tight_layout()
    return _save(fig, path, plt)


def _save(fig, path: Path, plt) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
