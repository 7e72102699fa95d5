"""`hybrid-drake sweep` (issue 14): strict sweep files, a tiny sweep on a LocalCluster through the
CLI (the same metrics as that run on its own), resume, failed, hanging and worker-killing runs
recorded, same seed same runs, the Wilson interval.

Runs are the `stand` scenario cut to 1.5 s; the whole file simulates three of them."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

TINY = """\
name: tiny
scenario: stand
samples: {samples}
seed: 3
set: [duration=1.5]
parameters:
  friction: {{uniform: [0.6, 1.0], set: [{{path: plant.friction}}]}}
expect: {{fell: false}}
time_limit_s: 300
"""


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", *args], capture_output=True, text=True,
                          timeout=600)


def read_table(path: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


class SweepFileErrorsTest(unittest.TestCase):
    """Bad sweep files end with exit 2 and one line naming the file and the key, before any run."""

    CASES = {
        "unknown key": ("sampels: 2\n", "sampels"),
        "two distributions": ("parameters:\n  friction: {grid: [0.5], uniform: [0.4, 1.0], "
                              "set: [{path: plant.friction}]}\n", "parameters.friction"),
        "low above high": ("parameters:\n  friction: {uniform: [1.0, 0.4], set: [{path: plant.friction}]}\n",
                           "parameters.friction.uniform"),
        "NaN": ("parameters:\n  friction: {uniform: [0.4, .nan], set: [{path: plant.friction}]}\n",
                "parameters.friction.uniform[1]"),
        "value the scenario rejects": ("parameters:\n  friction: {uniform: [-1.0, 0.0], "
                                       "set: [{path: plant.friction}]}\n", "plant.friction"),
    }

    def test_bad_sweep_files_exit_2_with_one_line(self):
        with tempfile.TemporaryDirectory() as d:
            for label, (extra, key) in self.CASES.items():
                with self.subTest(label):
                    path = Path(d) / "bad.yaml"
                    path.write_text("name: bad\nscenario: stand\n" + extra)
                    proc = cli("sweep", str(path), "--out", str(Path(d) / "out"))
                    self.assertEqual(proc.returncode, 2, proc.stderr)
                    lines = proc.stderr.strip().splitlines()
                    self.assertEqual(len(lines), 1, proc.stderr)
                    self.assertIn(str(path), lines[0])
                    self.assertIn(key, lines[0])
                    self.assertFalse((Path(d) / "out" / "runs.jsonl").exists())

    def test_shipped_sweeps_load_and_every_run_is_valid(self):
        from hybrid_drake.app.sweep_plan import plan_runs, validate_runs
        from hybrid_drake.config.resources import sweeps_dir
        from hybrid_drake.config.sweep_config import load_sweep

        names = sorted(p.stem for p in sweeps_dir().glob("*.yaml"))
        self.assertEqual(names, ["jump_boxes", "model_error", "push_recovery"])
        for name in names:
            sweep = load_sweep(name)
            validate_runs(sweep, plan_runs(sweep))


class SweepPlanTest(unittest.TestCase):
    def test_same_seed_same_runs_and_more_samples_keep_the_first(self):
        from hybrid_drake.app.sweep_plan import plan_runs
        from hybrid_drake.config.sweep_config import load_sweep

        a, b = plan_runs(load_sweep("push_recovery", 4)), plan_runs(load_sweep("push_recovery", 4))
        self.assertEqual([(r.run_id, r.params) for r in a], [(r.run_id, r.params) for r in b])
        more = plan_runs(load_sweep("push_recovery", 6))
        self.assertEqual([r.run_id for r in more[:4]], [r.run_id for r in a])
        self.assertEqual(len({r.run_id for r in more}), 6)
        first = a[0].params
        force = json.loads(next(o for o in a[0].overrides if o.startswith("disturbances[0].force=")).split("=")[1])
        self.assertAlmostEqual(math.hypot(force[0], force[1]), first["push_force_n"])
        self.assertAlmostEqual(math.degrees(math.atan2(force[1], force[0])) % 360, first["push_direction_deg"])


class WilsonTest(unittest.TestCase):
    def test_against_hand_computation(self):
        from hybrid_drake.app.sweep_outputs import wilson_interval

        # 8 of 10, z = 1.96: p = 0.8, z^2/n = 0.384146, centre = (0.8 + 0.192073) / 1.384146 = 0.716740,
        # half = 1.96 / 1.384146 * sqrt(0.8 * 0.2 / 10 + 3.841459 / 400) = 1.415999 * 0.160011 = 0.226576
        lo, hi = wilson_interval(8, 10)
        self.assertAlmostEqual(lo, 0.716740 - 0.226576, places=5)
        self.assertAlmostEqual(hi, 0.716740 + 0.226576, places=5)
        # 0 of 5: centre = half = (z^2 / 10) / (1 + z^2 / 5) = 0.384146 / 1.768292 = 0.217242
        lo, hi = wilson_interval(0, 5)
        self.assertAlmostEqual(lo, 0.0, places=9)
        self.assertAlmostEqual(hi, 2 * 0.217242, places=5)
        self.assertEqual(wilson_interval(0, 0), (0.0, 1.0))


class SweepRunTest(unittest.TestCase):
    def test_cli_sweep_on_a_local_cluster_then_resume(self):
        with tempfile.TemporaryDirectory() as d:
            sweep, out = Path(d) / "tiny.yaml", Path(d) / "out"
            sweep.write_text(TINY.format(samples=1))
            proc = cli("sweep", str(sweep), "--workers", "2", "--out", str(out))
            self.assertEqual(proc.returncode, 0, proc.stderr)
            self.assertIn("Dask dashboard: http", proc.stderr)
            self.assertIn("run/s", proc.stderr + proc.stdout)  # the progress bar over runs
            (first,) = read_table(out / "table.parquet")
            self.assertEqual((first["status"], first["success"], first["fell"]), ("ok", True, False))
            self.assertEqual(first["sim_time_s"], 1.5)
            self.assertTrue(0.6 <= first["friction"] <= 1.0)
            for name in ("summary.json", "success.png", "runs.jsonl"):
                self.assertTrue((out / name).is_file(), name)
            self.assert_same_as_a_run_on_its_own(sweep, first, Path(d) / "alone")

            proc = cli("sweep", str(sweep), "--workers", "2", "--out", str(out), "--samples", "2", "--quiet")
            self.assertEqual(proc.returncode, 0, proc.stderr)
            self.assertIn("2 runs, 1 already done", proc.stderr)
            rows = read_table(out / "table.parquet")
            self.assertEqual(len(rows), 2)
            self.assertEqual(rows[0], first)  # the finished run was not run again
            self.assertEqual(len((out / "runs.jsonl").read_text().splitlines()), 2)
            summary = json.loads((out / "summary.json").read_text())
            self.assertEqual(summary["success"]["n"], 2)

    def assert_same_as_a_run_on_its_own(self, sweep_file: Path, row: dict, out: Path) -> None:
        from hybrid_drake.app.run import run_scenario
        from hybrid_drake.app.sweep_plan import plan_runs
        from hybrid_drake.config.sweep_config import load_sweep

        sweep = load_sweep(sweep_file)
        (spec,) = plan_runs(sweep)
        alone = run_scenario(sweep.scenario_path, out, spec.overrides, progress=False, replay=False, plots=False)
        for key in ("distance_m", "max_tilt_deg", "final_yaw_rad", "velocity_tracking_rmse_mps"):
            self.assertEqual(row[key], alone.metrics[key], key)  # bit for bit: runs are deterministic
        self.assertEqual(row["estimator.position_rmse_m"], alone.metrics["estimator"]["position_rmse_m"])

    def test_raising_and_hanging_runs_are_recorded_not_fatal(self):
        from hybrid_drake.app.sweep import run_sweep
        from hybrid_drake.app.sweep_plan import plan_runs
        from hybrid_drake.app.sweep_task import execute_run
        from hybrid_drake.config.sweep_config import load_sweep

        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "tiny.yaml"
            path.write_text(TINY.format(samples=2))
            sweep = load_sweep(path)
            raising = f"seed={plan_runs(sweep)[0].seed}"

            def flaky(task: dict) -> dict:  # a closure: Dask ships it to the worker by value
                if raising in task["overrides"]:
                    raise RuntimeError("solver blew up")
                return execute_run({**task, "time_limit_s": 0.5})  # far less than the run needs: a hang

            result = run_sweep(sweep, Path(d) / "out", workers=1, progress=False, execute=flaky)
            rows = read_table(result.table)
            self.assertEqual([r["status"] for r in rows], ["error", "timeout"])
            self.assertIn("RuntimeError: solver blew up", rows[0]["reason"])
            self.assertIn("time limit of 0.5 s", rows[1]["reason"])
            self.assertEqual([r["success"] for r in rows], [False, False])
            self.assertEqual(result.summary["status"], {"error": 1, "timeout": 1})
            again = run_sweep(sweep, Path(d) / "out", workers=1, progress=False, execute=flaky)
            self.assertEqual(again.executed, 0)  # failed runs are finished runs, unless --retry-failed


    def test_a_dead_worker_is_replaced_and_its_run_retried(self):
        from hybrid_drake.app.sweep import run_sweep
        from hybrid_drake.config.sweep_config import load_sweep

        with tempfile.TemporaryDirectory() as d:
            path, died = Path(d) / "tiny.yaml", Path(d) / "died"
            path.write_text(TINY.format(samples=1))

            def dies_once(task: dict) -> dict:  # no simulation: the worker process itself goes away
                import os

                if not died.exists():
                    died.touch()
                    os._exit(1)
                return {"run_id": task["run_id"], "status": "ok", "reason": "", "metrics": {"fell": False},
                        "run_wall_s": 0.0}

            result = run_sweep(load_sweep(path), Path(d) / "out", workers=1, progress=False, execute=dies_once)
            self.assertTrue(died.exists())
            self.assertEqual(result.summary["status"], {"ok": 1})

if __name__ == "__main__":
    unittest.main()
