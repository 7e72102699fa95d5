"""`hybrid-drake run` outputs and exit codes: strict metrics.json with seed, overrides and version;
atomic output folders; `--out` checked before simulating; exit 3 for internal errors."""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import tempfile
import unittest
from pathlib import Path
from unittest import mock

from hybrid_drake.app.cli import EXIT_BAD_INPUT, EXIT_INTERNAL, main
from hybrid_drake.app.outputs import json_safe, package_version, write_json

SHORT = ["--set", "duration=0.2", "--set", "expect.fell=null"]


def _reject_constant(name: str):
    raise ValueError(f"not strict JSON: {name}")


def run_main(*args: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(list(args))
    return code, err.getvalue()


class RunOutputsTest(unittest.TestCase):
    def setUp(self):
        self.dir = Path(tempfile.mkdtemp())
        self.addCleanup(shutil.rmtree, self.dir, True)

    def test_metrics_are_strict_json_and_an_earlier_run_is_replaced_whole(self):
        out = self.dir / "run"
        out.mkdir()
        (out / "error.log").write_text("from an earlier run\n")
        code, err = run_main("run", "stand", "--out", str(out), "--quiet", *SHORT)
        self.assertIn(code, (0, 1), err)  # 0.2 s is too short for stand's final-height checks
        metrics = json.loads((out / "metrics.json").read_text(), parse_constant=_reject_constant)
        self.assertEqual(metrics["seed"], 0)
        self.assertEqual(metrics["overrides"], ["duration=0.2", "expect.fell=null"])
        self.assertEqual(metrics["version"], package_version())
        self.assertFalse((out / "error.log").exists())  # the old folder went, not merged
        self.assertEqual(sorted(p.name for p in out.iterdir()), ["log.npz", "metrics.json", "plots.png", "replay.html"])
        self.assertEqual([p.name for p in self.dir.iterdir()], ["run"])  # no staging folders left

    def test_json_has_null_never_nan(self):
        path = self.dir / "m.json"
        write_json(path, {"a": math.nan, "b": [math.inf, 1.0], "c": {"d": -math.inf}})
        self.assertEqual(json.loads(path.read_text(), parse_constant=_reject_constant),
                         {"a": None, "b": [None, 1.0], "c": {"d": None}})
        self.assertIsNone(json_safe(float("nan")))

    def test_out_that_is_a_file_fails_before_simulating(self):
        target = self.dir / "file"
        target.write_text("keep me\n")
        for out in (target, target / "below", self.dir):  # self.dir holds a foreign file
            with self.subTest(out=str(out)), mock.patch("hybrid_drake.app.run.build_simulation") as build:
                code, err = run_main("run", "stand", "--out", str(out), "--quiet", *SHORT)
                self.assertEqual(code, EXIT_BAD_INPUT, err)
                self.assertEqual(len(err.strip().splitlines()), 1, err)
                self.assertIn("--out", err)
                build.assert_not_called()
        self.assertEqual(target.read_text(), "keep me\n")

    def test_internal_error_exits_3_with_traceback_in_out_folder(self):
        out = self.dir / "run"
        with mock.patch("hybrid_drake.app.run.build_simulation", side_effect=RuntimeError("boom\nsecond line")):
            code, err = run_main("run", "stand", "--out", str(out), "--quiet", *SHORT)
        self.assertEqual(code, EXIT_INTERNAL)
        lines = err.strip().splitlines()
        self.assertEqual(len(lines), 1, err)
        log = out.absolute() / "error.log"
        self.assertEqual(lines[0], f"error: internal error: RuntimeError: boom second line (traceback in {log})")
        self.assertIn("Traceback", log.read_text())
        self.assertEqual([p.name for p in out.iterdir()], ["error.log"])

    def test_internal_error_before_the_out_folder_is_known(self):
        with mock.patch("hybrid_drake.app.run.find_scenario", side_effect=KeyError("x")):
            code, err = run_main("run", "stand", "--quiet")
        self.assertEqual(code, EXIT_INTERNAL)
        log = Path(err.rsplit("(traceback in ", 1)[1].rstrip(")\n"))
        self.addCleanup(log.unlink)
        self.assertIn("KeyError", log.read_text())

    def test_interrupted_run_leaves_the_earlier_folder_alone(self):
        out = self.dir / "run"
        out.mkdir()
        (out / "metrics.json").write_text("{}\n")
        with mock.patch("hybrid_drake.app.run.build_simulation", side_effect=KeyboardInterrupt):
            code, _ = run_main("run", "stand", "--out", str(out), "--quiet", *SHORT)
        self.assertEqual(code, 130)
        self.assertEqual([p.name for p in out.iterdir()], ["metrics.json"])
        self.assertEqual([p.name for p in self.dir.iterdir()], ["run"])


if __name__ == "__main__":
    unittest.main()
