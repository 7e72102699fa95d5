"""Bad scenario files: each gets one clear line naming file, key and what is allowed; exit 2."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import textwrap
import unittest
from pathlib import Path

from hybrid_drake.config.scenario import load_scenario
from hybrid_drake.config.typed_yaml import ConfigError

GOOD = """
name: ok
duration: 1.0
commands:
  - {t: 0.0, behavior: drive_step, gait: trot, drive_velocity: [0.5, 0.0]}
"""

# (label, file text, key the message must name, words it must contain)
BAD = [
    ("unknown key", "name: x\nduration: 1.0\nduraton: 2.0\n", "duraton", "unknown key; allowed"),
    ("nested unknown key", "name: x\nduration: 1\nplant: {time_stp: 0.001}\n", "plant.time_stp", "allowed: time_step"),
    ("wrong type", "name: x\nduration: fast\n", "duration", "must be a number"),
    ("negative duration", "name: x\nduration: -1.0\n", "duration", "must be >= 0.01 s"),
    ("unknown gait", "name: x\nduration: 1\ncommands:\n  - {t: 0.0, gait: moonwalk}\n",
     "commands[0].gait", "allowed: stand, trot"),
    ("zero-size obstacle",
     "name: x\nduration: 1\nterrain:\n  obstacles:\n    - {center: [1, 0, 0], size: [0.1, 0, 0.1]}\n",
     "terrain.obstacles[0].size", "must be > 0"),
    ("bad behavior", "name: x\nduration: 1\ncommands:\n  - {t: 0.0, behavior: fly}\n",
     "commands[0].behavior", "allowed: drive_step, jump"),
    ("short vector", "name: x\nduration: 1\ncommands:\n  - {t: 0.0, drive_velocity: [1.0]}\n",
     "commands[0].drive_velocity", "needs 2 numbers"),
    ("missing name", "duration: 1.0\n", "name", "is required"),
    ("bad estimator", "name: x\nduration: 1\nestimator: {variant: magic}\n", "estimator.variant",
     "allowed: wheel_aware, baseline"),
    ("controller override", "name: x\nduration: 1\ncontroller: {gains: {kp_legs: [1, 2, 3]}}\n",
     "controller.gains.kp_legs", "unknown key"),
    ("estimator override", "name: x\nduration: 1\ncontroller: {estimator: {kapa: 100}}\n",
     "controller.estimator.kapa", "unknown key"),
    ("sensors unknown key", "name: x\nduration: 1\nsensors: {imu: {gyro_nois: 0.0}}\n", "sensors.imu.gyro_nois",
     "unknown key; allowed: gyro_noise, accel_noise"),
    ("sensors NaN", "name: x\nduration: 1\nsensors: {joint_encoders: {velocity_noise: .nan}}\n",
     "sensors.joint_encoders.velocity_noise", "must be a finite number"),
    ("sensors bias vector", "name: x\nduration: 1\nsensors: {imu: {accel_bias: [0.1]}}\n",
     "sensors.imu.accel_bias", "needs 3 numbers"),
    ("bad tire", "name: x\nduration: 1\nplant: {tire_collision: torus}\n", "plant.tire_collision",
     "allowed: hull, spheroid"),
    ("unknown robot", "name: x\nduration: 1\nrobot: spot\n", "robot", "available: wheeled_mini_cheetah"),
    ("yaml syntax", "name: x\nduration: [1\n", "", "invalid YAML"),
    ("variant in the controller", "name: x\nduration: 1\ncontroller: {estimator: {variant: baseline}}\n",
     "controller.estimator.variant", "it is `estimator.variant`"),
]
# The malformed-input corpus's last holes (issue 23, part 9), each checked through the CLI too.
HOLES = [
    ("tiny duration", "name: x\nduration: 1e-12\n", "duration", "must be >= 0.01 s"),  # was a ZeroDivisionError
    ("robot named by the file", "name: x\nduration: 1\nrobot: spot\n", "robot", "no model folder 'spot'"),
    ("controller not a mapping", "name: x\nduration: 1\ncontroller: []\n", "controller", "must be a mapping"),
    ("tiny plant step", "name: x\nduration: 1\nplant: {time_step: 1e-9}\n", "plant.time_step",
     "must be in [0.0001, 0.002] s"),  # was accepted, then ran for ever
]


class ScenarioErrorTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.addCleanup(self.dir.cleanup)

    def write(self, text: str) -> Path:
        path = Path(self.dir.name) / "scenario.yaml"
        path.write_text(textwrap.dedent(text))
        return path

    def test_good_file_loads(self):
        sc = load_scenario(self.write(GOOD))
        self.assertEqual(sc.commands[0].gait, "trot")

    def test_each_bad_file_names_its_key(self):
        for label, text, key, words in BAD + HOLES:
            with self.subTest(label):
                path = self.write(text)
                with self.assertRaises(ConfigError) as ctx:
                    load_scenario(path)
                message = str(ctx.exception)
                self.assertIn(str(path), message)
                self.assertEqual(ctx.exception.key, key)
                self.assertIn(words, message)

    def test_each_hole_is_closed_at_its_bound(self):
        """The bounds themselves load: the shortest run and the finest plant step a user could mean."""
        path = self.write("name: x\nduration: 0.01\nplant: {time_step: 0.0001}\ncontroller: null\n")
        sc = load_scenario(path)
        self.assertEqual((sc.duration, sc.plant.time_step), (0.01, 1e-4))
        for key in ("duration=0.0099", "plant.time_step=0.000099", "controller=0", "controller=[]"):
            with self.subTest(key), self.assertRaises(ConfigError):
                load_scenario(path, [key])

    def test_missing_file(self):
        with self.assertRaises(ConfigError) as ctx:
            load_scenario(Path(self.dir.name) / "nope.yaml")
        self.assertIn("file not found", str(ctx.exception))

    def test_set_override_is_validated(self):
        path = self.write(GOOD)
        self.assertEqual(load_scenario(path, ["duration=2.5"]).duration, 2.5)
        self.assertEqual(load_scenario(path, ["plant.friction=0.5"]).plant.friction, 0.5)
        with self.assertRaises(ConfigError) as ctx:
            load_scenario(path, ["plant.friction=slippery"])
        self.assertEqual(ctx.exception.key, "plant.friction")
        sc = load_scenario(path, ["commands[0].drive_velocity=[1.0, 0.2]", "expect.fell=false"])
        self.assertEqual(sc.commands[0].drive_velocity, [1.0, 0.2])
        self.assertIs(sc.expect.fell, False)
        with self.assertRaises(ConfigError) as ctx:
            load_scenario(path, ["commands[3].t=1.0"])
        self.assertIn("no list entry 3", str(ctx.exception))


class CliBadInputTest(unittest.TestCase):
    """Through the real console entry: one line on stderr, exit code 2, no traceback."""

    def run_cli(self, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", *args], capture_output=True, text=True,
                              timeout=120)

    def test_bad_files_exit_2_with_one_line(self):
        with tempfile.TemporaryDirectory() as d:
            for label, text, _key, words in BAD[:4] + BAD[4:6]:
                with self.subTest(label):
                    path = Path(d) / "bad.yaml"
                    path.write_text(text)
                    proc = self.run_cli("run", str(path), "--quiet")
                    self.assertEqual(proc.returncode, 2, proc.stderr)
                    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("INFO:")]
                    self.assertEqual(len(lines), 1, proc.stderr)
                    self.assertIn(words, lines[0])
                    self.assertNotIn("Traceback", proc.stderr)

    def test_the_holes_exit_2_naming_file_and_key(self):
        with tempfile.TemporaryDirectory() as d:
            for label, text, key, words in HOLES:
                with self.subTest(label):
                    path = Path(d) / "hole.yaml"
                    path.write_text(text)
                    proc = self.run_cli("run", str(path), "--quiet", "--out", str(Path(d) / "out"))
                    self.assertEqual(proc.returncode, 2, proc.stderr)
                    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("INFO:")]
                    self.assertEqual(len(lines), 1, proc.stderr)
                    self.assertTrue(lines[0].startswith(f"error: {path}: {key}: "), lines[0])
                    self.assertIn(words, lines[0])
                    self.assertFalse((Path(d) / "out").exists())

    def test_missing_file_exit_2(self):
        proc = self.run_cli("run", "/nonexistent/scenario.yaml")
        self.assertEqual(proc.returncode, 2)
        self.assertIn("file not found", proc.stderr)
        self.assertNotIn("Traceback", proc.stderr)


if __name__ == "__main__":
    unittest.main()
