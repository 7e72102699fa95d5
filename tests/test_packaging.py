"""The wheel carries the models, scenarios, diagrams and hardware packages (package-dir mapping)."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import unittest
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class WheelContentsTest(unittest.TestCase):
    def test_wheel_has_data_and_mapped_packages(self):
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                            "-w", d, str(ROOT)], check=True, capture_output=True, timeout=300)
            (wheel,) = Path(d).glob("hybrid_drake-*.whl")
            names = set(zipfile.ZipFile(wheel).namelist())
        for needed in ("hybrid_drake/diagrams/simulation.py", "hybrid_drake/diagrams/controller.py",
                       "hybrid_drake/hardware/__init__.py",
                       "hybrid_drake/models/wheeled_mini_cheetah/wheeled_mini_cheetah.urdf",
                       "hybrid_drake/models/wheeled_mini_cheetah/wheel.obj",
                       "hybrid_drake/models/wheeled_mini_cheetah/params.yaml",
                       "hybrid_drake/models/wheeled_mini_cheetah/scene.dmd.yaml",
                       "hybrid_drake/scenarios/drive_straight.yaml",
                       "hybrid_drake/sweeps/push_recovery.yaml"):
            self.assertIn(needed, names)

    def test_resources_found_from_the_installed_package(self):
        from hybrid_drake.config.resources import find_scenario, robot_dir

        self.assertTrue((robot_dir("wheeled_mini_cheetah") / "wheeled_mini_cheetah.urdf").is_file())
        self.assertEqual(find_scenario("stand").name, "stand.yaml")
        from hybrid_drake.config.sweep_config import find_sweep

        self.assertEqual(find_sweep("push_recovery").name, "push_recovery.yaml")


if __name__ == "__main__":
    unittest.main()
