"""The tire collision choice (scenario `plant.tire_collision`, hardware `virtual.plant.tire_collision`)
reaches the plant: the geometry SceneGraph holds for each wheel is the chosen one."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np
import yaml
from pydrake.geometry import Convex, Ellipsoid
from pydrake.systems.framework import DiagramBuilder

from hybrid_drake.config.resources import scenarios_dir
from hybrid_drake.config.scenario import TIRE_COLLISIONS, PlantConfig, load_scenario
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.sim.plant import add_plant

ROBOT = "wheeled_mini_cheetah"
HARDWARE = bundled_config_path()


def tire_shapes(plant, scene_graph, robot: RobotModel) -> list:
    """The proximity shape of each wheel link, leg order."""
    inspector = scene_graph.model_inspector()
    shapes = []
    for leg in robot.legs:
        ids = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(f"{leg}_wheel_link"))
        assert all(inspector.GetProximityProperties(g) is not None for g in ids)
        shapes.append([inspector.GetShape(g) for g in ids])
    return shapes


class ScenarioTireTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.robot = RobotModel.load(ROBOT)

    def plant_shapes(self, cfg: PlantConfig) -> list:
        builder = DiagramBuilder()
        plant, scene_graph, _ = add_plant(builder, cfg, self.robot)
        plant.Finalize()
        self.assertEqual(plant.num_actuators(), 16)
        return tire_shapes(plant, scene_graph, self.robot)

    def test_the_default_is_the_hull(self):
        self.assertEqual(PlantConfig().tire_collision, "hull")
        sc = load_scenario(scenarios_dir() / "drive_straight.yaml")
        self.assertEqual(sc.plant.tire_collision, "hull")
        self.assertEqual(TIRE_COLLISIONS, ("hull", "spheroid"))

    def test_each_choice_registers_its_geometry(self):
        hull = self.plant_shapes(PlantConfig(tire_collision="hull"))
        spheroid = self.plant_shapes(PlantConfig(tire_collision="spheroid"))
        for shapes in (hull, spheroid):
            self.assertEqual([len(s) for s in shapes], [1, 1, 1, 1])
        for (h,), (s,) in zip(hull, spheroid, strict=True):
            self.assertIsInstance(h, Convex)
            self.assertEqual(h.GetConvexHull().num_vertices(), 1632)  # the torus wheel.obj, 96 x 32
            self.assertIsInstance(s, Ellipsoid)
            # a_end in the wheel plane (x, z), the fitted half width along the axle y
            np.testing.assert_allclose([s.a(), s.c()], self.robot.tire[0], atol=1e-9)
            self.assertTrue(self.robot.tire[1] < s.b() < self.robot.tire[0])

    def test_the_override_reaches_the_plant(self):
        sc = load_scenario(scenarios_dir() / "drive_straight.yaml", ["plant.tire_collision=spheroid"])
        self.assertEqual(sc.plant.tire_collision, "spheroid")
        (shape,), *_ = self.plant_shapes(sc.plant)
        self.assertIsInstance(shape, Ellipsoid)

    def test_a_model_without_the_variant_is_refused(self):
        params = dataclasses.replace(self.robot.params, tire_collisions={"hull": "wheeled_mini_cheetah.urdf"})
        robot = dataclasses.replace(self.robot, params=params)
        with self.assertRaises(ConfigError) as err:
            add_plant(DiagramBuilder(), PlantConfig(tire_collision="spheroid"), robot)
        self.assertIn("tire_collisions", str(err.exception))
        self.assertIn("spheroid", str(err.exception))


class VirtualRobotTireTest(unittest.TestCase):
    def test_the_hardware_choice_reaches_the_virtual_robot(self):
        from hybrid_drake.hardware.virtual.virtual_robot import VirtualRobot

        cfg = load_hardware_config(HARDWARE)
        robot = RobotModel.load(cfg.robot)
        kinds = {}
        for tire in TIRE_COLLISIONS:
            plant = dataclasses.replace(cfg.virtual.plant, tire_collision=tire)
            c = dataclasses.replace(cfg, virtual=dataclasses.replace(cfg.virtual, plant=plant))
            vrobot = VirtualRobot(c, robot, f"tire-test-{tire}")
            try:
                sg = vrobot.diagram.GetSubsystemByName("scene_graph")
                kinds[tire] = {type(s[0]) for s in tire_shapes(vrobot.plant, sg, robot)}
            finally:
                for bus in vrobot.buses.values():
                    bus.shutdown()
        self.assertEqual(kinds, {"hull": {Convex}, "spheroid": {Ellipsoid}})

    def test_a_bad_value_is_one_line_and_exit_2(self):
        data = yaml.safe_load(HARDWARE.read_text())
        data["virtual"]["plant"]["tire_collision"] = "torus"
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "bad.yaml"
            path.write_text(yaml.safe_dump(data))
            with self.assertRaises(ConfigError):
                load_hardware_config(path)
            cli = [sys.executable, "-m", "hybrid_drake.app.cli", "hardware", str(path), "--bus", "virtual"]
            run = subprocess.run([*cli, "--duration", "1"], capture_output=True, text=True, timeout=120)
        self.assertEqual(run.returncode, 2, run.stderr)
        lines = run.stderr.strip().splitlines()
        self.assertEqual(len(lines), 1, run.stderr)
        for word in (str(path), "virtual.plant.tire_collision", "allowed: hull, spheroid"):
            self.assertIn(word, lines[0])


if __name__ == "__main__":
    unittest.main()
