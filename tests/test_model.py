"""The model folder: mass, joints, limits, leg order, completeness, scene, tire contact point."""

from __future__ import annotations

import dataclasses
import importlib.util
import shutil
import tempfile
import unittest
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hybrid_drake.config.resources import models_dir
from hybrid_drake.config.scenario import TIRE_COLLISIONS
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.model import kinematics
from hybrid_drake.model.robot_model import RobotModel, tire_of_mesh
from hybrid_drake.sim.plant import add_scene

ROBOT = "wheeled_mini_cheetah"


def build_scene(robot: RobotModel, time_step: float = 0.001, tire: str = "hull"):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=time_step, contact_model="point",
                                                                discrete_contact_approximation="lagged"), builder)
    add_scene(plant, robot, tire)
    plant.Finalize()
    return builder.Build(), plant, scene_graph


class ModelFolderTest(unittest.TestCase):
    def test_every_model_folder_is_complete(self):
        folders = [p for p in models_dir().iterdir() if (p / "params.yaml").is_file()]
        self.assertIn(ROBOT, [p.name for p in folders])
        for folder in folders:
            robot = RobotModel.load(folder.name)
            for path in (folder / "README.md", robot.urdf_path, robot.scene_path, folder / "controller.yaml"):
                self.assertTrue(path.is_file(), f"{folder.name} lacks {path.name}")

    def test_scene_steps_without_warnings(self):
        robot = RobotModel.load(ROBOT)
        with self.assertNoLogs("drake", level="WARNING"):
            diagram, plant, _ = build_scene(robot)
            simulator = Simulator(diagram)
            simulator.AdvanceTo(0.05)


class RobotFiguresTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.robot = RobotModel.load(ROBOT)

    def test_total_mass_is_thesis_figure(self):
        self.assertAlmostEqual(self.robot.total_mass, 12.5, delta=0.125)  # within 1 %

    def test_sixteen_actuated_joints_with_limits(self):
        diagram, plant, _ = build_scene(self.robot)
        self.assertEqual(plant.num_actuators(), 16)
        names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()]
        self.assertEqual(names, self.robot.joint_names)
        expected_effort = {"abad": 18.0, "hip": 18.0, "knee": 27.0, "wheel": 2.1}
        for i in plant.GetJointActuatorIndices():
            act = plant.get_joint_actuator(i)
            kind = act.joint().name().split("_")[1]
            self.assertAlmostEqual(act.effort_limit(), expected_effort[kind], msg=act.name())
            if kind == "wheel":
                self.assertEqual(act.joint().type_name(), "revolute")  # URDF continuous
                self.assertTrue(np.isinf(act.joint().position_upper_limits()[0]))
                self.assertAlmostEqual(act.joint().velocity_upper_limits()[0], 2150 * 2 * np.pi / 60, places=2)
            else:
                lo, hi = act.joint().position_lower_limits()[0], act.joint().position_upper_limits()[0]
                self.assertTrue(np.isfinite(lo) and np.isfinite(hi) and lo < hi)
                self.assertGreater(act.default_rotor_inertia(), 0.0)
                self.assertGreater(act.default_gear_ratio(), 1.0)

    def test_leg_order_and_hip_positions(self):
        self.assertEqual(self.robot.legs, ["FR", "FL", "HR", "HL"])
        hips = self.robot.leg_geometry.hip_offsets
        np.testing.assert_array_equal(np.sign(hips[:, 0]), [1, 1, -1, -1])  # front, front, hind, hind
        np.testing.assert_array_equal(np.sign(hips[:, 1]), [-1, 1, -1, 1])  # right, left, right, left
        np.testing.assert_array_equal(np.sign(self.robot.leg_geometry.l1), [-1, 1, -1, 1])


class TireScene:
    """The scene built once, for placing the robot and asking Drake where its tires touch the ground."""

    def __init__(self, robot: RobotModel, tire: str):
        self.robot = robot
        self.diagram, self.plant, self.scene_graph = build_scene(robot, tire=tire)
        self.context = self.diagram.CreateDefaultContext()
        self.ground = self.plant.GetCollisionGeometriesForBody(self.plant.GetBodyByName("ground"))[0]

    def contact(self, q_leg: np.ndarray, depth: float, spin: float = 0.37):
        """Places the robot so Eq. 4.4's touch-down point of every leg sits `depth` below z = 0, each
        wheel turned by `spin`, and returns per leg (penetration depth, contact point, Eq. 4.4's
        point) of the tire's deepest geometry (its lowest point) with the ground."""
        robot, plant = self.robot, self.plant
        pc = plant.GetMyMutableContextFromRoot(self.context)
        q = np.tile(q_leg, (4, 1))
        q[[0, 2], 0] *= -1  # mirror the abad roll on the right legs so every wheel tilts alike
        p_cp = kinematics.touchdown_point(robot.leg_geometry, q) + robot.leg_geometry.hip_offsets
        for name, angle in zip(robot.leg_joint_names, q.ravel(), strict=True):
            plant.GetJointByName(name).set_angle(pc, angle)
        for name in robot.wheel_joint_names:
            plant.GetJointByName(name).set_angle(pc, spin)
        # Body level; per leg the height differs with roll, so test legs one at a time.
        results = []
        for leg in range(4):
            z = -p_cp[leg, 2] - depth
            plant.SetFreeBodyPose(pc, plant.GetBodyByName("body"), RigidTransform([0.0, 0.0, z]))
            query = self.scene_graph.get_query_output_port().Eval(self.scene_graph.GetMyContextFromRoot(self.context))
            wheel = plant.GetBodyByName(f"{robot.legs[leg]}_wheel_link")
            tire = set(plant.GetCollisionGeometriesForBody(wheel))
            pairs = [pp for pp in query.ComputePointPairPenetration()
                     if self.ground in (pp.id_A, pp.id_B) and tire & {pp.id_A, pp.id_B}]
            expected = p_cp[leg] + [0.0, 0.0, z]
            if not pairs:
                results.append((0.0, None, expected))
                continue
            pp = max(pairs, key=lambda pp: pp.depth)
            results.append((pp.depth, 0.5 * (pp.p_WCa + pp.p_WCb), expected))
        return results


def load_generator(robot: RobotModel):
    spec = importlib.util.spec_from_file_location(f"{robot.name}_generate", robot.folder / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class TireSourceTest(unittest.TestCase):
    """a_end and b_end have one source, generate.py; the controller reads them from the tire mesh."""

    def test_generated_files_are_current(self):
        robot = RobotModel.load(ROBOT)
        gen = load_generator(robot)
        self.assertEqual((robot.folder / "wheel.obj").read_text(), gen.wheel_obj(), "rerun generate.py")
        self.assertEqual(robot.urdf_path.read_text(), gen.urdf(), "rerun generate.py")
        self.assertEqual(robot.params.tire_collisions, gen.TIRE_URDFS)
        self.assertEqual(tuple(robot.params.tire_collisions), TIRE_COLLISIONS)  # every PlantConfig choice
        for tire in TIRE_COLLISIONS:
            self.assertEqual(robot.plant_urdf(tire).read_text(), gen.urdf(tire), f"rerun generate.py ({tire})")

    def test_tire_urdfs_differ_only_in_the_tire_collision(self):
        robot = RobotModel.load(ROBOT)
        hull, spheroid = (robot.plant_urdf(t).read_text().splitlines() for t in ("hull", "spheroid"))
        self.assertEqual(len(hull), len(spheroid))
        diff = [(a, b) for a, b in zip(hull, spheroid, strict=True) if a != b]
        self.assertEqual(len(diff), 4)  # one collision element per wheel
        for a, b in diff:
            self.assertIn("declare_convex", a)
            self.assertIn("drake:ellipsoid", b)
        self.assertEqual(robot.with_tire("spheroid").tire, robot.tire)

    def test_tire_is_read_from_the_collision_mesh(self):
        robot = RobotModel.load(ROBOT)
        self.assertEqual(robot.tire, (0.05, 0.02))  # thesis 4.2 wheel radius; chosen 40 mm tire width
        self.assertEqual((robot.leg_geometry.a_end, robot.leg_geometry.b_end), robot.tire)

    def test_torus_radii(self):
        a, b = 0.07, 0.015
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 48, endpoint=False), np.linspace(0, 2 * np.pi, 16, endpoint=False))
        rho = (a - b) + b * np.cos(v)
        torus = np.stack([rho * np.cos(u), b * np.sin(v), rho * np.sin(u)], axis=-1).reshape(-1, 3)
        self.assertEqual(tire_of_mesh(torus), (a, b))

    def test_a_spheroid_that_does_not_fit_the_torus_is_refused(self):
        with tempfile.TemporaryDirectory() as tmp:
            robot = tire_variant(RobotModel.load(ROBOT), "spheroid", Path(tmp))
            good = robot.urdf_path.read_text()
            for bad in (good.replace('a="0.0500000"', 'a="0.0510000"', 1),  # not a_end in the wheel plane
                        good.replace('b="0.0288041"', 'b="0.0150000"', 1)):  # narrower than the tire
                robot.urdf_path.write_text(bad)
                with self.assertRaises(ConfigError) as err:
                    _ = dataclasses.replace(robot).tire  # a fresh instance reads the URDF again
                self.assertIn("spheroid", str(err.exception))

    def test_spheroid_error_against_a_brute_force_torus(self):
        # generate.py's closed-form lowest points against the lowest vertex of a dense torus and of a
        # dense spheroid, each sampled independently of the formulas.
        gen = load_generator(RobotModel.load(ROBOT))
        c = gen.tire_spheroid_axis()
        r, b = gen.A_END - gen.B_END, gen.B_END
        u, v = np.meshgrid(np.linspace(-0.3, 0.3, 1201), np.linspace(-np.pi, np.pi, 2001))
        rho = r + b * np.cos(v)
        torus = np.stack([rho * np.sin(u), b * np.sin(v), -rho * np.cos(u)], axis=-1).reshape(-1, 3)
        lat = np.linspace(-np.pi / 2, np.pi / 2, 2001)
        lon = np.linspace(-0.3, 0.3, 1201)
        la, lo = np.meshgrid(lat, lon)
        spheroid = np.stack([gen.A_END * np.cos(la) * np.sin(lo), c * np.sin(la),
                             -gen.A_END * np.cos(la) * np.cos(lo)], axis=-1).reshape(-1, 3)
        for tilt in (0.0, 0.3, 0.8):
            down = np.array([0.0, np.sin(tilt), -np.cos(tilt)])
            low = [pts[np.argmax(pts @ down)] for pts in (torus, spheroid)]
            self.assertAlmostEqual(float(np.linalg.norm(low[1] - low[0])), gen.torus_spheroid_error(c, tilt),
                                   delta=3e-5, msg=f"tilt {tilt}")


def tire_variant(robot: RobotModel, tire: str, folder: Path) -> RobotModel:
    """The robot read from its `tire` URDF, in a copy of its model folder in `folder` (to edit)."""
    target = folder / robot.name
    shutil.copytree(robot.folder, target)
    return dataclasses.replace(robot.with_tire(tire), folder=target)


class TireContactChecks:
    """Sweeps of where a tire geometry touches flat ground against Eq. 4.4 (issue 10: within 1 mm
    for every roll the abad joints allow, within 0.5 mm over a wheel revolution)."""

    DEPTH = 5e-4  # m, push the Eq. 4.4 point this far into the ground and measure
    TIRE = ""

    @classmethod
    def setUpClass(cls):
        model = RobotModel.load(ROBOT)
        cls.robot = model.with_tire(cls.TIRE)
        cls.scene = TireScene(model, cls.TIRE)
        q_stance, _ = kinematics.inverse_kinematics(model.leg_geometry, model.default_stance())
        cls.hip, cls.knee = q_stance[1, 1], q_stance[1, 2]
        lo, hi = model.leg_position_limits
        cls.rolls = (lo[1, 0], hi[1, 0])

    def test_tire_reads_back_the_figure(self):
        self.assertEqual(self.robot.tire, (0.05, 0.02))

    def roll_sweep(self):
        """Worst |depth error|, xy offset and their hypotenuse, abad over its range in 0.01 rad steps."""
        worst_depth, worst_xy, worst = 0.0, 0.0, 0.0
        for roll in np.arange(self.rolls[0], self.rolls[1] + 1e-9, 0.01):
            for depth, mid, p_expected in self.scene.contact(np.array([roll, self.hip, self.knee]), self.DEPTH):
                self.assertIsNotNone(mid, f"no tire contact at abad {roll:.3f}")
                xy = float(np.linalg.norm(mid[:2] - p_expected[:2]))
                worst_depth = max(worst_depth, abs(depth - self.DEPTH))
                worst_xy = max(worst_xy, xy)
                worst = max(worst, float(np.hypot(xy, depth - self.DEPTH)))
        print(f"\n{self.TIRE} tire vs Eq. 4.4 over roll: depth error {worst_depth * 1e3:.3f} mm, "
              f"contact xy offset {worst_xy * 1e3:.3f} mm, distance {worst * 1e3:.3f} mm")
        return worst_depth, worst_xy, worst

    def revolution_sweep(self):
        """Worst spread over a wheel turn (36 angles) of the lowest point's depth and of its position,
        at seven rolls over the abad range, every leg."""
        spins = np.linspace(0.0, 2 * np.pi, 37)[:-1] + 0.013
        worst_depth, worst_point = 0.0, 0.0
        for roll in (self.rolls[0], -0.4, -0.1, 0.0, 0.23, 0.55, self.rolls[1]):
            rows = [self.scene.contact(np.array([roll, self.hip, self.knee]), self.DEPTH, s) for s in spins]
            self.assertTrue(all(r[1] is not None for row in rows for r in row), f"no contact at abad {roll:.2f}")
            depth = np.array([[r[0] for r in row] for row in rows])
            point = np.array([[r[1] for r in row] for row in rows])
            worst_depth = max(worst_depth, float(np.ptp(depth, axis=0).max()))
            worst_point = max(worst_point, float(np.ptp(point, axis=0).max()))
        print(f"\n{self.TIRE} tire over a wheel turn: depth spread {worst_depth * 1e3:.4f} mm, "
              f"contact point spread {worst_point * 1e3:.4f} mm")
        return worst_depth, worst_point


class HullTireContactTest(TireContactChecks, unittest.TestCase):
    """The torus as a convex hull (96 segments around, 32 around the tube): the model's tire."""

    TIRE = "hull"

    def test_contact_point_over_the_abad_range(self):
        worst_depth, worst_xy, _ = self.roll_sweep()
        # Bounds of the polygon: tube chord sag b_end (1 - cos(pi / 32)) = 0.096 mm plus the sag around
        # a_end (1 - cos(pi / 96)) = 0.027 mm; the contact sits on a vertex, up to b_end sin(pi / 32)
        # = 1.96 mm across and a_end sin(pi / 96) = 1.64 mm along the track. README states the figures.
        self.assertLess(worst_depth, 0.123e-3)
        self.assertLess(worst_xy, 2.56e-3)

    def test_contact_point_over_a_wheel_revolution(self):
        spread_depth, spread_point = self.revolution_sweep()
        # The lowest point rises and falls by the sag around, a_end (1 - cos(pi / 96)) = 0.027 mm
        # (issue 10: within 0.5 mm), but hops from vertex to vertex, 2 a_end sin(pi / 96) = 3.27 mm.
        self.assertLess(spread_depth, 0.028e-3)
        self.assertLess(spread_point, 3.28e-3)


class SpheroidTireContactTest(TireContactChecks, unittest.TestCase):
    """The spheroid fitted to the torus (generate.py tire_spheroid_axis), the fast alternative."""

    TIRE = "spheroid"

    def test_contact_point_over_the_abad_range(self):
        worst_depth, _, worst = self.roll_sweep()
        # Over the abad range the spheroid's lowest point is at most 0.995 mm from the torus's (0.44 mm
        # in height, 0.95 mm across the track), the largest at rolls 0.4 and 0.8 rad. Issue 10: 1 mm.
        self.assertLess(worst_depth, 0.45e-3)
        self.assertLess(worst, 1e-3)

    def test_contact_point_over_a_wheel_revolution(self):
        # Round about the spin axis: turning the wheel moves neither the lowest point nor its place.
        spread_depth, spread_point = self.revolution_sweep()
        self.assertLess(spread_depth, 1e-6)
        self.assertLess(spread_point, 1e-6)


if __name__ == "__main__":
    unittest.main()
