"""`hybrid-drake bench --quick` end to end through the CLI: it runs and writes every figure.

No timing thresholds here (a loaded machine must not fail the suite); the targets are printed
by the bench itself.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

REALTIME = ("estimators_and_replay", "estimators", "no_estimators", "plant_only")
BLOCKS = ("input_modifier", "stand_hold", "estimator_wheel_aware_all_contact", "estimator_wheel_aware_trot",
          "estimator_baseline_all_contact", "estimator_baseline_trot")


class BenchCommandTest(unittest.TestCase):
    def test_quick_bench_writes_every_figure(self):
        with tempfile.TemporaryDirectory() as out:
            path = Path(out) / "bench.json"
            cmd = [sys.executable, "-m", "hybrid_drake.app.cli", "bench", "--quick", "--out", str(path)]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=out)
            self.assertEqual(proc.returncode, 0, proc.stderr[-2000:])
            figures = json.loads(path.read_text())
            history = (Path(out) / "bench" / "history.jsonl").read_text().splitlines()
        self.assertEqual(len(history), 1)
        self.assertIn("commit", json.loads(history[0]))
        # The CPU budget: every block's row, and rows that add up to the total.
        for scenario in ("drive_straight", "gait_trot"):
            entry = figures["budget"][scenario]
            table = {k: v for k, v in entry.items() if k not in ("sim_s", "loggers", "plant_replay")}
            # The plant's row is its replay from the run's own commands, which retraced the run.
            self.assertTrue(entry["plant_replay"]["exact"], (scenario, entry["plant_replay"]))
            self.assertEqual(table["plant step + Drake IMU sensors (C++)"]["ms_per_sim_s"],
                             entry["plant_replay"]["cpp_ms_per_sim_s"])
            for row in ("wbic", "mpc", "footstep_planner", "state_estimator", "plant step + Drake IMU sensors (C++)"):
                self.assertGreater(table[row]["ms_per_sim_s"], 0.0, (scenario, row))
            parts = sum(v["ms_per_sim_s"] for k, v in table.items() if k != "total")
            self.assertAlmostEqual(parts, table["total"]["ms_per_sim_s"], delta=1e-6)
            self.assertIn(f"CPU budget, {scenario}", proc.stdout)
        self.assertEqual(figures["blas_threads"], "1")
        for name in REALTIME:
            fig = figures["realtime"][name]
            self.assertEqual(fig["sim_s"], 2.0, name)
            self.assertTrue(math.isfinite(fig["realtime_factor"]) and fig["realtime_factor"] > 0.0, name)
            self.assertAlmostEqual(fig["realtime_factor"], fig["sim_s"] / fig["wall_s"], places=9)
            self.assertIn(f"{fig['realtime_factor']:.2f}x", proc.stdout)
        # The full loop (issue 10's figure), run as `run` runs it, without the per-block timing.
        fig = figures["realtime"]["full_loop"]
        self.assertEqual(fig["sim_s"], 3.0)
        self.assertTrue(math.isfinite(fig["cpu_ms_per_sim_s"]) and fig["cpu_ms_per_sim_s"] > 0.0, fig)
        self.assertIn(f"untimed: {fig['cpu_ms_per_sim_s']:.0f} ms of CPU per simulated s", proc.stdout)
        for name in BLOCKS:
            fig = figures["blocks"][name]
            self.assertTrue(0.0 < fig["p50_ms"] <= fig["p99_ms"], name)
            self.assertIn(name, proc.stdout)
        # The estimator ran on the simulated run's samples from the end of the stand-up (t = 1 s to
        # 2 s at 500 Hz, both ends included), less the 10 % warm-up.
        n = 501
        self.assertEqual(figures["blocks"]["estimator_wheel_aware_trot"]["ticks"], n - n // 10)
        # MPC (N = 5 and 10 in --quick) and WBIC (trot and all-in-contact) ticks, none failed.
        for key in ("N5", "N10"):
            row = figures["mpc"][key]
            self.assertTrue(0.0 < row["tick_p50_ms"] <= row["tick_p99_ms"], key)
            self.assertEqual(row["failed"], 0, key)
            self.assertIn(f"mpc {key}", proc.stdout)
        for schedule, row in figures["wbic"].items():
            self.assertTrue(0.0 < row["p50_ms"] <= row["p99_ms"], schedule)
            self.assertEqual(row["qp_failures"], 0, schedule)


if __name__ == "__main__":
    unittest.main()
