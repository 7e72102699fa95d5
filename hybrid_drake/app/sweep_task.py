"""One run of a sweep, as a Dask task: the simulation runs in a child process of the worker.

Why a child process: it can be killed when it exceeds its time limit (a thread cannot), a crash
in native code (a segfault, an out-of-memory kill) fails that run only and never the worker, and
every run starts from a fresh interpreter, exactly as `hybrid-drake run` would. Starting it costs
about a second of imports. The task returns a record and never raises for a run's own failure.

    python -m hybrid_drake.app.sweep_task TASK.json RESULT.json   (the child; internal)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REASON_CHARS = 300  # a table cell, not a log


def execute_run(task: dict) -> dict:
    """Runs `task` (RunSpec.task) in a child process; returns {run_id, status, reason, metrics, run_wall_s}.

    status: ok (metrics written), error (bad input or an exception, reason says which),
    crashed (the process died), timeout (killed at the time limit)."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hybrid-drake-sweep-") as tmp:
        task_file, result_file = Path(tmp) / "task.json", Path(tmp) / "result.json"
        task_file.write_text(json.dumps(task))
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        cmd = [sys.executable, "-m", "hybrid_drake.app.sweep_task", str(task_file), str(result_file)]
        with subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              env=env, cwd=tmp) as proc:
            try:
                _, err = proc.communicate(timeout=task["time_limit_s"])
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
                return _record(task, "timeout", f"exceeded the time limit of {task['time_limit_s']:g} s", None, start)
        if result_file.is_file():
            result = json.loads(result_file.read_text())
            return _record(task, result["status"], result.get("reason"), result.get("metrics"), start)
        tail = " ".join(err.decode(errors="replace").split())[-REASON_CHARS:]
        why = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exited with code {proc.returncode}"
        return _record(task, "crashed", f"run process {why}: {tail}", None, start)


def _record(task: dict, status: str, reason: str | None, metrics: dict | None, start: float) -> dict:
    return {"run_id": task["run_id"], "status": status, "reason": (reason or "")[:REASON_CHARS],
            "metrics": metrics, "run_wall_s": time.perf_counter() - start}


def _exit_with_parent() -> None:
    """Ends this process when its worker dies (a killed worker would otherwise leave it running)."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def main(argv: list[str]) -> int:
    _exit_with_parent()
    from hybrid_drake.app.outputs import RunFailedError, write_json
    from hybrid_drake.app.run import run_scenario
    from hybrid_drake.config.typed_yaml import ConfigError

    task_file, result_file = Path(argv[0]), Path(argv[1])
    task = json.loads(task_file.read_text())
    scenario = task_file.parent / Path(task["scenario_file"]).name  # shipped as text: workers may be remote
    scenario.write_text(task["scenario_text"])
    try:
        run = run_scenario(scenario, task_file.parent / "run", task["overrides"], progress=False, replay=False,
                           plots=False)
        result = {"status": "ok", "metrics": run.metrics}
    except ConfigError as err:
        result = {"status": "error", "reason": f"bad input: {err.key}: {err.message}"}
    except RunFailedError as err:
        result = {"status": "error", "reason": f"{type(err.cause).__name__}: {err.cause}"}
    except Exception as err:  # noqa: BLE001 -- any failure of the run is that run's result
        result = {"status": "error", "reason": f"{type(err).__name__}: {err}"}
    write_json(result_file, result)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
