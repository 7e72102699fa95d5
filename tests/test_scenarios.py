"""Scenario regression: every file in scenarios/ runs and meets its `expect` block.

One test method per scenario file, generated at import, so a regression names its scenario.
"""

from __future__ import annotations

import json
import tempfile
import unittest
from pathlib import Path

from hybrid_drake.app.run import run_scenario
from hybrid_drake.config.resources import scenarios_dir

OUTPUTS = ("metrics.json", "log.npz", "plots.png", "replay.html")
DESIGN_KEYS = ("scenario", "sim_time_s", "wall_time_s", "realtime_factor", "fell", "distance_m", "final_base_xyz",
               "final_yaw_rad", "velocity_tracking_rmse_mps", "max_tilt_deg", "estimator", "estimator_shadow",
               "swings", "work_j", "jump", "timing", "rates_hz", "faults")


class ScenarioRegressionTest(unittest.TestCase):
    def check_scenario(self, path: Path) -> None:
        with tempfile.TemporaryDirectory() as out:
            result = run_scenario(path, out, progress=False)
            self.assertEqual(result.failures, [], f"{path.name}: {result.failures}")
            for name in OUTPUTS:
                self.assertTrue((Path(out) / name).stat().st_size > 0, name)
            metrics = json.loads((Path(out) / "metrics.json").read_text())
            for key in DESIGN_KEYS:
                self.assertIn(key, metrics)


def _make(path: Path):
    return lambda self: self.check_scenario(path)


for _path in sorted(scenarios_dir().glob("*.yaml")):
    setattr(ScenarioRegressionTest, f"test_{_path.stem}", _make(_path))


class ScenarioSetTest(unittest.TestCase):
    def test_foundation_scenarios_exist(self):
        names = {p.stem for p in scenarios_dir().glob("*.yaml")}
        self.assertLessEqual({"stand", "drive_straight", "obstacle_bump"}, names)
        # Issue #7 (driving-stepping): the thesis's experiments, each with its expect.
        driving_stepping = {"drive_straight_3mps", "trot_in_place", "trot_while_driving", "walk_and_turn",
                            "pose_offsets", "yaw_offset_stepping", "push_while_trotting"}
        gaits = {f"gait_{g}" for g in ("walk", "trot", "pace", "bound", "pronk", "amble")}
        self.assertLessEqual(driving_stepping | gaits, names)
        # Issue #11 (driving assistant, 5.3).
        self.assertLessEqual({"drive_only", "push_while_driving", "push_yaw_while_driving", "stuck_wheel",
                             "slow_turn"}, names)
        # Issue #12 (driving-jumping, 5.1.2): by hand, triggered by the terrain, and not triggered.
        self.assertLessEqual({"jump_while_driving", "jump_over_box", "jump_onto_step", "no_false_jump"}, names)


if __name__ == "__main__":
    unittest.main()
