"""`hybrid-drake run` end to end: outputs, the progress bar, and the exit code of a failed expect."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path


class RunCommandTest(unittest.TestCase):
    def test_failed_expect_exits_nonzero_and_says_which(self):
        with tempfile.TemporaryDirectory() as out:
            proc = subprocess.run(
                [sys.executable, "-m", "hybrid_drake.app.cli", "run", "stand", "--out", out,
                 "--set", "duration=1.2", "--set", "expect.min_distance_m=50"],
                capture_output=True, text=True, timeout=300)
            self.assertEqual(proc.returncode, 1, proc.stderr)
            self.assertIn("expect.min_distance_m", proc.stderr)
            self.assertIn("sim s", proc.stderr)  # the progress bar, in simulated seconds
            metrics = json.loads((Path(out) / "metrics.json").read_text())
            self.assertEqual(metrics["sim_time_s"], 1.2)
            self.assertTrue((Path(out) / "replay.html").read_text().startswith("<"))

    def test_diagram_command_writes_graph(self):
        with tempfile.TemporaryDirectory() as out:
            target = Path(out) / "d.svg"
            proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "diagram", "stand",
                                   "--out", str(target)], capture_output=True, text=True, timeout=300)
            self.assertEqual(proc.returncode, 0, proc.stderr)
            written = target if target.exists() else target.with_suffix(".dot")
            text = written.read_text()
            for block in ("stand_hold", "input_modifier", "imu", "wheel_encoders"):
                self.assertIn(block, text)


if __name__ == "__main__":
    unittest.main()
