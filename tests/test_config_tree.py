"""One configuration tree for simulation and hardware (issue 23, part 6): a scenario and a hardware
config use the same section and key names for the same thing, loaded by the same code.

Each test writes one section once and loads it into both a scenario and the bundled hardware config
(or its simulated robot's `virtual:` section), then compares what came out; and the hardware
config's `commands:` is refused where a scenario's is (part 9).
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import tempfile
import typing
import unittest
from pathlib import Path

from hybrid_drake.app.cli import main
from hybrid_drake.config.scenario import Scenario, load_scenario
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.hardware.config import HardwareConfig, VirtualConfig
from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config, with_timeline

SHIPPED = bundled_config_path().read_text()
SHIPPED_ESTIMATOR = "estimator: {variant: wheel_aware, shadow: true}\n"
SHIPPED_PLANT = "  plant: {time_step: 0.001, tire_collision: spheroid}   # s: 1 kHz\n"
OUT_OF_ORDER = "commands:\n  - {t: 1.0, gait: trot}\n  - {t: 0.5, gait: stand}\n"


class SameTreeTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.addCleanup(self.dir.cleanup)

    def scenario(self, section: str) -> Path:
        path = Path(self.dir.name) / "scenario.yaml"
        path.write_text(f"name: x\nduration: 1.0\n{section}")
        return path

    def hardware(self, section: str, virtual: str = "") -> Path:
        """The shipped hardware config with `section` (top-level YAML, in place of the shipped
        `estimator:` line when it has one) and `virtual` (YAML lines under `virtual:`, in place of
        the shipped `plant:` line)."""
        text = SHIPPED
        if section.startswith("estimator:"):
            text = text.replace(SHIPPED_ESTIMATOR, "")
        if virtual:
            text = text.replace(SHIPPED_PLANT, "".join(f"  {line}\n" for line in virtual.splitlines()))
        path = Path(self.dir.name) / "hardware.yaml"
        path.write_text(text + section)
        return path

    def both(self, section: str, virtual: str = "") -> tuple[Scenario, HardwareConfig]:
        """`section` in a scenario, and in the hardware config: at its top level, or (with `virtual`,
        the same keys for its simulated robot) `virtual` under `virtual:`."""
        hw = self.hardware("", virtual) if virtual else self.hardware(section)
        return load_scenario(self.scenario(section)), load_hardware_config(hw)

    def test_shared_sections_have_one_type(self):
        """Every top-level key both have is the same dataclass (or type) in both; the simulated
        robot's `plant` and `sensors.imu` are the scenario's."""
        s, h = typing.get_type_hints(Scenario), typing.get_type_hints(HardwareConfig)
        shared = set(s) & set(h)
        self.assertGreaterEqual(shared, {"robot", "commands", "controller", "estimator"})
        for key in shared:
            self.assertEqual(s[key], h[key], key)
        v = typing.get_type_hints(VirtualConfig)
        self.assertIs(v["plant"], s["plant"])
        self.assertIs(typing.get_type_hints(v["sensors"])["imu"], typing.get_type_hints(s["sensors"])["imu"])

    def test_the_same_estimator_section(self):
        sc, hw = self.both("estimator: {variant: baseline, shadow: true}\n")
        self.assertEqual(sc.estimator, hw.estimator)
        self.assertEqual((hw.estimator.variant, hw.estimator.shadow), ("baseline", True))
        # The variant is written once; the estimator block of both runs it.
        self.assertEqual(sc.controller.estimator.variant, "baseline")
        self.assertEqual(hw.controller.estimator.variant, "baseline")
        self.assertEqual(sc.controller.estimator, hw.controller.estimator)

    def test_the_same_controller_section(self):
        """`controller:` is layered over the robot's controller.yaml in both (it was a hardware-only
        schema of three flags there)."""
        section = "controller: {gains: {kd_wheel: 0.5}, estimator: {kappa: 90.0}, rates: {mpc_hz: 100.0}}\n"
        sc, hw = self.both(section)
        self.assertEqual(sc.controller, hw.controller)
        self.assertEqual((hw.controller.gains.kd_wheel, hw.controller.estimator.kappa), (0.5, 90.0))
        self.assertEqual(hw.controller.hold, load_scenario(self.scenario("")).controller.hold)  # the defaults

    def test_the_same_plant_section(self):
        plant = "plant: {time_step: 0.0005, friction: 0.6, tire_collision: spheroid}"
        sc, hw = self.both(f"{plant}\n", virtual=plant)
        self.assertEqual(sc.plant, hw.virtual.plant)
        self.assertEqual(hw.virtual.plant.time_step, 0.0005)

    def test_the_same_imu_section(self):
        sc, hw = self.both("sensors: {imu: {gyro_noise: 0.004, accel_bias: [0.1, 0.0, 0.0]}}\n",
                           virtual="sensors: {imu: {gyro_noise: 0.004, accel_bias: [0.1, 0.0, 0.0]}}\n"
                                   "plant: {time_step: 0.001, tire_collision: spheroid}")
        self.assertEqual(sc.sensors.imu, hw.virtual.sensors.imu)

    def test_the_same_bad_values_are_refused_alike(self):
        """The same wrong value, the same message (after the file and the key path's prefix)."""
        cases = [("estimator: {variant: magic}\n", "", "estimator.variant", "estimator.variant"),
                 ("estimator: {shadow_estimator: false}\n", "", "estimator.shadow_estimator",
                  "estimator.shadow_estimator"),
                 ("controller: {estimator: {variant: baseline}}\n", "", "controller.estimator.variant",
                  "controller.estimator.variant"),
                 ("controller: []\n", "", "controller", "controller"),
                 (OUT_OF_ORDER, "", "commands", "commands"),
                 ("plant: {time_step: 1e-9}\n", "plant: {time_step: 1e-9}", "plant.time_step",
                  "virtual.plant.time_step")]
        for section, virtual, sc_key, hw_key in cases:
            with self.subTest(section):
                with self.assertRaises(ConfigError) as sc:
                    load_scenario(self.scenario(section))
                with self.assertRaises(ConfigError) as hw:
                    load_hardware_config(self.hardware("" if virtual else section, virtual))
                self.assertEqual((sc.exception.key, hw.exception.key), (sc_key, hw_key))
                self.assertEqual(sc.exception.message, hw.exception.message)

    def test_a_timeline_file_is_a_scenario_timeline(self):
        """`--commands FILE` replaces the sections it has; its `controller:` is layered as the config's
        and its `commands:` checked as a scenario's."""
        cfg = load_hardware_config(bundled_config_path())
        path = Path(self.dir.name) / "timeline.yaml"
        path.write_text("commands:\n  - {t: 0.0, gait: stand}\nlocomotion: true\n"
                        "controller: {gains: {kd_wheel: 0.5}}\nestimator: {variant: baseline}\n")
        run = with_timeline(cfg, path)
        self.assertEqual((run.locomotion, run.estimator.variant, run.controller.estimator.variant), (True, "baseline",
                                                                                                    "baseline"))
        self.assertEqual(run.controller.gains.kd_wheel, 0.5)
        self.assertEqual(run.mpc_execution, cfg.mpc_execution)  # not in the file: the config's
        path.write_text(OUT_OF_ORDER)
        with self.assertRaises(ConfigError) as ctx:
            with_timeline(cfg, path)
        self.assertEqual((ctx.exception.file, ctx.exception.key), (str(path), "commands"))


class HardwareCliHolesTest(unittest.TestCase):
    """Part 9 through the `hardware` command: exit 2 and one line naming the file and the key."""

    def test_out_of_order_commands_exit_2(self):
        with tempfile.TemporaryDirectory() as d:
            bad = Path(d) / "bad.yaml"
            bad.write_text(SHIPPED + OUT_OF_ORDER)
            proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "hardware", str(bad), "--bus",
                                   "virtual-lockstep", "--duration", "0.1"], capture_output=True, text=True,
                                  timeout=300)
            self.assertEqual(proc.returncode, 2, proc.stderr)
            lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("INFO:")]
            self.assertEqual(lines, [f"error: {bad}: commands: entries must be in increasing t"])
            self.assertEqual(proc.stdout, "")  # refused before any bus was opened

    def test_bad_timeline_file_and_robot_exit_2(self):
        with tempfile.TemporaryDirectory() as d:
            timeline, robot = Path(d) / "timeline.yaml", Path(d) / "robot.yaml"
            timeline.write_text(OUT_OF_ORDER)
            robot.write_text(SHIPPED.replace("robot: wheeled_mini_cheetah", "robot: spot"))
            cases = [(["hardware", str(bundled_config_path()), "--bus", "virtual-lockstep", "--commands",
                       str(timeline)], f"error: {timeline}: commands: "),
                     (["hardware", str(robot), "--bus", "virtual-lockstep"], f"error: {robot}: robot: no model folder"),
                     (["hardware", str(bundled_config_path()), "--bus", "virtual-lockstep", "--duration", "1e-12"],
                      "error: <input>: --duration: must be in [0.01, ")]
            for argv, start in cases:
                with self.subTest(argv[-1]):
                    err = io.StringIO()
                    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                        self.assertEqual(main(argv), 2)
                    self.assertEqual(len(err.getvalue().strip().splitlines()), 1, err.getvalue())
                    self.assertTrue(err.getvalue().startswith(start), err.getvalue())


if __name__ == "__main__":
    unittest.main()
