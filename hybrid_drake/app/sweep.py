"""`hybrid-drake sweep`: a sweep's runs on Dask distributed, resumable, then its table and plots.

The client plans the runs (sweep_plan), checks every run's scenario before starting, skips the
runs its ledger (runs.jsonl in the output folder) already holds, and submits the rest: to a
LocalCluster of one single-threaded worker per core, or to the scheduler `--scheduler` names.
Each finished run is appended to the ledger at once, so an interrupted sweep loses only the
runs in flight. A run that fails, hangs or kills its worker is a failed row, never the end of
the sweep (the nanny replaces a dead worker; Dask retries a task whose worker died, up to
`distributed.scheduler.allowed-failures` times, before it is recorded as crashed).
"""

from __future__ import annotations

import json
import logging
import os
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from hybrid_drake.app import sweep_outputs as so
from hybrid_drake.app.outputs import json_safe, write_json
from hybrid_drake.app.sweep_plan import RunSpec, plan_runs, validate_runs
from hybrid_drake.app.sweep_task import REASON_CHARS, execute_run
from hybrid_drake.config.sweep_config import Sweep, load_sweep
from hybrid_drake.config.typed_yaml import ConfigError

LEDGER = "runs.jsonl"
OUTPUTS = frozenset({LEDGER, "table.parquet", "summary.json", "success.png"})


@dataclass
class SweepResult:
    out_dir: Path
    table: Path
    summary: dict
    executed: int  # runs run now (the others came from the ledger)


def check_sweep_out(out: Path) -> Path:
    """The output folder: new, empty, or an earlier sweep's (to resume); never a user's files."""
    out = Path(os.path.abspath(out))
    if out.exists() and not out.is_dir():
        raise ConfigError(out, "--out", "is a file, not a folder")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in OUTPUTS and p.suffix != ".png")
        if foreign:
            raise ConfigError(out, "--out", f"holds files that are not a sweep's outputs ({', '.join(foreign[:3])})")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(out, "--out", f"cannot create it: {err.strerror or err}") from None
    return out


def read_ledger(path: Path) -> dict[str, dict]:
    """Finished runs by id; a line cut short by an interrupt is ignored, a later record wins."""
    records: dict[str, dict] = {}
    if not path.is_file():
        return records
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "run_id" in rec and "status" in rec:
            records[rec["run_id"]] = rec
    return records


def _append(path: Path, record: dict) -> None:
    with path.open("a") as f:
        f.write(json.dumps(json_safe(record), allow_nan=False) + "\n")
        f.flush()
        os.fsync(f.fileno())


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _client(scheduler: str | None, workers: int | None):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as err:
            raise ConfigError(None, "--scheduler", f"cannot reach {scheduler}: {err}") from None
    with warnings.catch_warnings():  # 8787 taken: Dask picks another port, and we print the one it took
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:8787", silence_logs=logging.ERROR)
    return Client(cluster)


def run_sweep(sweep: Sweep, out_dir: Path | str | None = None, *, scheduler: str | None = None,
              workers: int | None = None, retry_failed: bool = False, progress: bool = True,
              execute: Callable[[dict], dict] = execute_run) -> SweepResult:
    """Runs the sweep's missing runs and writes the outputs; `execute` is the task (tests wrap it)."""
    cfg = sweep.config
    if workers is not None and not 1 <= workers <= 4096:
        raise ConfigError(None, "--workers", "must be in [1, 4096]")
    out = check_sweep_out(Path(out_dir) if out_dir else Path("out") / "sweeps" / cfg.name)
    runs = plan_runs(sweep)
    validate_runs(sweep, runs)
    ledger = out / LEDGER
    records = read_ledger(ledger)
    keep = {"ok"} if retry_failed else {"ok", "error", "crashed", "timeout"}
    todo = [r for r in runs if records.get(r.run_id, {}).get("status") not in keep]
    print(f"sweep {cfg.name}: {len(runs)} runs, {len(runs) - len(todo)} already done in {out}/", file=sys.stderr)
    if todo:
        _execute(sweep, todo, records, ledger, scheduler, workers, progress, execute)
    base_expect = cfg.expect is None
    rows = so.build_rows(runs, records, cfg, base_expect)
    so.write_table(rows, out / "table.parquet")
    summary = so.summarize(rows, cfg)
    write_json(out / "summary.json", summary)
    so.save_plots(rows, cfg, summary, out)
    return SweepResult(out, out / "table.parquet", summary, len(todo))


def _execute(sweep: Sweep, todo: list[RunSpec], records: dict[str, dict], ledger: Path, scheduler: str | None,
             workers: int | None, progress: bool, execute: Callable[[dict], dict]) -> None:
    from dask.distributed import as_completed

    text = sweep.scenario_path.read_text()
    client = _client(scheduler, workers)
    try:
        n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
        print(f"Dask dashboard: {client.dashboard_link} ({n_workers} workers)", file=sys.stderr)
        futures = {}
        for spec in todo:
            task = spec.task(text, sweep.scenario_path.name, sweep.config.time_limit_s)
            fut = client.submit(execute, task, key=f"run-{sweep.config.name}-{spec.run_id}", pure=False)
            futures[fut.key] = (fut, spec)
        done = 0
        with tqdm(total=len(todo), unit="run", desc=sweep.config.name, disable=not progress) as bar:
            for fut in as_completed([f for f, _ in futures.values()]):
                _, spec = futures.pop(fut.key)  # dropped here: the cluster forgets the result
                record = _collect(fut, spec)
                records[spec.run_id] = record
                _append(ledger, record)
                done += record["status"] == "ok"
                bar.set_postfix_str(f"{done} ok", refresh=False)
                bar.update(1)
    finally:
        client.close()
        if not scheduler and client.cluster is not None:
            client.cluster.close()


def _collect(fut, spec: RunSpec) -> dict:
    """The task's record; a task that raised or whose workers kept dying is a failed record."""
    if fut.status == "finished":
        return fut.result()
    try:
        exc = fut.exception()
    except Exception as err:  # noqa: BLE001 -- cancelled futures raise here
        exc = err
    status = "crashed" if type(exc).__name__ == "KilledWorker" else "error"
    reason = " ".join(f"{type(exc).__name__}: {exc}".split())[:REASON_CHARS]
    return {"run_id": spec.run_id, "status": status, "reason": reason, "metrics": None, "run_wall_s": None}


def cli_sweep(path: str, out: str | None, scheduler: str | None, workers: int | None, samples: int | None,
              retry_failed: bool, progress: bool) -> int:
    sweep = load_sweep(path, samples)
    result = run_sweep(sweep, out, scheduler=scheduler, workers=workers, retry_failed=retry_failed,
                       progress=progress)
    s = result.summary["success"]
    lo, hi = s["ci95"]
    rate = "n/a" if s["rate"] is None else f"{100 * s['rate']:.0f} %"
    print(f"{sweep.config.name}: {s['successes']}/{s['n']} runs succeeded ({rate}, 95 % interval "
          f"{100 * lo:.0f}-{100 * hi:.0f} %); {result.executed} run now; status {result.summary['status']}")
    print(f"outputs in {result.out_dir}/ (table.parquet, summary.json, {LEDGER}, plots)")
    return 0
