"""`hybrid-drake compare` (issue 10 part 5): the comparison of two runs' metrics, and the command end to end."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path
from unittest import mock

from hybrid_drake.app import compare as cmp
from hybrid_drake.app.compare import Criteria, Tolerance, compare_metrics, table_markdown


def metrics(**changes) -> dict:
    """A metrics.json of a driving run (the fields the comparison reads)."""
    out = {"fell": False, "expect_failures": [], "distance_m": 4.7, "swings": {"total": 6, "per_leg": [2, 1, 2, 1]},
           "velocity_tracking_rmse_mps": 0.05, "yaw_rate_tracking_rmse_radps": 0.02,
           "estimator": {"position_rmse_m": 0.01, "velocity_rmse_mps": 0.02}}
    for key, value in changes.items():
        node, *path = key.split("__")
        target = out
        for part in [node, *path][:-1]:
            target = target[part]
        target[[node, *path][-1]] = value
    return out


def failed(result: dict) -> set[str]:
    return {c["name"] for c in result["checks"] if not c["within"]}


class ToleranceTest(unittest.TestCase):
    def test_relative_above_the_floor_and_floor_below(self):
        tol = Tolerance(rel=0.02, floor=0.01)
        self.assertAlmostEqual(tol.allowed(4.7), 0.094)
        self.assertAlmostEqual(tol.allowed(-4.7), 0.094)
        self.assertEqual(tol.allowed(0.05), 0.01)
        self.assertEqual(tol.allowed(0.0), 0.01)

    def test_issue_figures(self):
        c = Criteria()
        self.assertEqual(c.distance_m.rel, 0.02)
        for name in ("velocity_tracking_rmse_mps", "yaw_rate_tracking_rmse_radps", "estimator_position_rmse_m",
                     "estimator_velocity_rmse_mps"):
            self.assertEqual(getattr(c, name).rel, 0.10, name)


class CompareMetricsTest(unittest.TestCase):
    def test_identical_runs_are_within(self):
        result = compare_metrics(metrics(), metrics())
        self.assertTrue(result["within"])
        self.assertEqual(failed(result), set())

    def test_distance_moved_by_more_than_two_percent(self):
        result = compare_metrics(metrics(), metrics(distance_m=4.7 * 1.025))
        self.assertFalse(result["within"])
        self.assertEqual(failed(result), {"distance_m"})
        check = next(c for c in result["checks"] if c["name"] == "distance_m")
        self.assertEqual(check["by"], "rel")
        self.assertAlmostEqual(check["delta"], 4.7 * 0.025)

    def test_distance_within_two_percent(self):
        self.assertTrue(compare_metrics(metrics(), metrics(distance_m=4.7 * 0.985))["within"])

    def test_fell_differs(self):
        result = compare_metrics(metrics(), metrics(fell=True))
        self.assertEqual(failed(result), {"fell"})

    def test_expect_verdict_differs(self):
        result = compare_metrics(metrics(), metrics(expect_failures=["expect.min_distance_m: wanted >= 5"]))
        self.assertEqual(failed(result), {"expect_passed"})
        # Both failing the same way is the same verdict.
        both = metrics(expect_failures=["x"])
        self.assertTrue(compare_metrics(both, copy.deepcopy(both))["within"])

    def test_swings_per_leg_differs_with_the_same_total(self):
        result = compare_metrics(metrics(), metrics(swings__per_leg=[1, 2, 2, 1]))
        self.assertEqual(failed(result), {"swings_per_leg"})
        result = compare_metrics(metrics(), metrics(swings__total=7, swings__per_leg=[3, 1, 2, 1]))
        self.assertEqual(failed(result), {"swings_total", "swings_per_leg"})

    def test_tracking_rmse_ten_percent(self):
        self.assertTrue(compare_metrics(metrics(), metrics(velocity_tracking_rmse_mps=0.054))["within"])
        self.assertEqual(failed(compare_metrics(metrics(), metrics(velocity_tracking_rmse_mps=0.056))),
                         {"velocity_tracking_rmse_mps"})
        self.assertEqual(failed(compare_metrics(metrics(), metrics(estimator__position_rmse_m=0.0125))),
                         {"estimator_position_rmse_m"})

    def test_near_zero_values_use_the_floor(self):
        # A standing robot: 1 mm of drift tripled, a 1e-4 rad/s yaw RMSE doubled: both under their floors.
        base = metrics(distance_m=0.001, yaw_rate_tracking_rmse_radps=1e-4)
        result = compare_metrics(base, metrics(distance_m=0.003, yaw_rate_tracking_rmse_radps=2e-4))
        self.assertTrue(result["within"], failed(result))
        self.assertEqual({c["name"]: c.get("by") for c in result["checks"]}["distance_m"], "floor")
        # ... but not a change larger than the floor itself.
        result = compare_metrics(base, metrics(distance_m=0.001 + 0.011, yaw_rate_tracking_rmse_radps=1e-4))
        self.assertEqual(failed(result), {"distance_m"})

    def test_missing_or_nan_metric_is_outside_unless_missing_in_both(self):
        self.assertEqual(failed(compare_metrics(metrics(), metrics(estimator=None))),
                         {"estimator_position_rmse_m", "estimator_velocity_rmse_mps"})
        self.assertTrue(compare_metrics(metrics(estimator=None), metrics(estimator=None))["within"])
        self.assertEqual(failed(compare_metrics(metrics(), metrics(distance_m=float("nan")))), {"distance_m"})

    def test_custom_criteria(self):
        strict = Criteria(distance_m=Tolerance(0.001, 0.0))
        self.assertEqual(failed(compare_metrics(metrics(), metrics(distance_m=4.71), strict)), {"distance_m"})

    def test_table_marks_what_is_outside(self):
        entry = {"scenario": "x", "base": {"cpu_ms_per_sim_s": 900.0}, "variant": {"cpu_ms_per_sim_s": 600.0},
                 "cpu_ratio": 600.0 / 900.0, **compare_metrics(metrics(), metrics(distance_m=5.0))}
        line = table_markdown([entry]).splitlines()[-1]
        self.assertIn("OUTSIDE", line)
        self.assertIn("+6.4% !", line)
        self.assertIn("0.67", line)


class FailedRunTest(unittest.TestCase):
    def test_a_run_that_raises_is_outside_with_its_traceback(self):
        def broken(*args, **kwargs):
            raise RuntimeError("plant exploded")

        with tempfile.TemporaryDirectory() as out, mock.patch.object(cmp, "build_simulation", broken):
            entry = cmp.compare_scenario(cmp.scenario_paths(["stand"])[0], Path(out) / "stand", ["duration=0.1"],
                                         ["plant.time_step=0.002"])
            self.assertFalse(entry["within"])
            self.assertEqual(entry["variant"]["status"], "error")
            self.assertIn("plant exploded", entry["variant"]["reason"])
            self.assertIn("RuntimeError", (Path(out) / "stand" / "variant" / "error.log").read_text())
            self.assertIn("error (base: RuntimeError", table_markdown([entry]))


class CompareCommandTest(unittest.TestCase):
    def compare(self, out: str, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "compare", "--scenarios", "stand",
                               "--set", "duration=0.3", "--out", out, *args], capture_output=True, text=True,
                              timeout=600)

    def test_two_ms_plant_on_a_short_stand(self):
        with tempfile.TemporaryDirectory() as out:
            proc = self.compare(out, "--variant", "plant.time_step=0.002")
            self.assertEqual(proc.returncode, 0, proc.stdout + proc.stderr)
            result = json.loads((Path(out) / "compare.json").read_text())
            self.assertEqual(result["variant"], ["plant.time_step=0.002"])
            (entry,) = result["scenarios"]
            self.assertEqual(entry["scenario"], "stand")
            self.assertTrue(entry["within"])
            self.assertGreater(entry["base"]["cpu_ms_per_sim_s"], 0)
            self.assertEqual(entry["base"]["sim_s"], 0.3)
            for run in ("base", "variant"):
                self.assertTrue((Path(out) / "stand" / run / "metrics.json").is_file())
            variant = json.loads((Path(out) / "stand" / "variant" / "metrics.json").read_text())
            self.assertEqual(variant["overrides"], ["duration=0.3", "plant.time_step=0.002"])
            self.assertIn("| stand | within |", (Path(out) / "compare.md").read_text())
            self.assertIn("| stand | within |", proc.stdout)

    def test_a_variant_that_changes_the_verdict_exits_1(self):
        # At 0.3 s the robot is still standing up: the base misses its final-height check, the variant,
        # whose bound is lowered, meets it.
        with tempfile.TemporaryDirectory() as out:
            proc = self.compare(out, "--variant", "expect.min_final_base_height_m=0.1")
            self.assertEqual(proc.returncode, 1, proc.stdout + proc.stderr)
            self.assertIn("| stand | OUTSIDE |", proc.stdout)
            self.assertIn("fail -> pass !", proc.stdout)
            self.assertIn("stand (base): expect.min_final_base_height_m", (Path(out) / "compare.md").read_text())

    def test_bad_variant_exits_2_naming_the_key(self):
        with tempfile.TemporaryDirectory() as out:
            proc = self.compare(out, "--variant", "plant.time_step=0.003")
            self.assertEqual(proc.returncode, 2, proc.stdout + proc.stderr)
            self.assertEqual(len(proc.stderr.strip().splitlines()), 1, proc.stderr)
            self.assertIn("time_step", proc.stderr)
            self.assertNotIn("Traceback", proc.stderr)
            self.assertFalse((Path(out) / "compare.json").exists())


if __name__ == "__main__":
    unittest.main()
