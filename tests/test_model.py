"""The model folder: mass, joints, limits, leg order, completeness, scene, tire contact point."""

from __future__ import annotations

import importlib.util
import unittest

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import LoadModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hybrid_drake.config.resources import models_dir
from hybrid_drake.model import kinematics
from hybrid_drake.model.robot_model import RobotModel, tire_of_mesh

ROBOT = "wheeled_mini_cheetah"


def build_scene(robot: RobotModel, time_step: float = 0.001):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=time_step, contact_model="point",
                                                                discrete_contact_approximation="lagged"), builder)
    parser = Parser(plant)
    parser.package_map().Add(robot.name, str(robot.folder))
    ProcessModelDirectives(LoadModelDirectives(str(robot.scene_path)), plant, parser)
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


def tire_ground_contact(robot: RobotModel, q_leg: np.ndarray, depth: float):
    """Places the robot so Eq. 4.4's touch-down point of every leg sits `depth` below z = 0 and
    returns, per leg, (penetration depth, contact point) that Drake computes for the tire."""
    diagram, plant, scene_graph = build_scene(robot)
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    q = np.tile(q_leg, (4, 1))
    q[[0, 2], 0] *= -1  # mirror the abad roll on the right legs so every wheel tilts alike
    p_cp = kinematics.touchdown_point(robot.leg_geometry, q) + robot.leg_geometry.hip_offsets
    for name, angle in zip(robot.leg_joint_names, q.ravel(), strict=True):
        plant.GetJointByName(name).set_angle(pc, angle)
    for name in robot.wheel_joint_names:
        plant.GetJointByName(name).set_angle(pc, 0.37)  # an arbitrary spin
    # Body level; per leg the height differs with roll, so test legs one at a time.
    results = []
    ground = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("ground"))[0]
    for leg in range(4):
        z = -p_cp[leg, 2] - depth
        plant.SetFreeBodyPose(pc, plant.GetBodyByName("body"), RigidTransform([0.0, 0.0, z]))
        query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
        wheel = plant.GetBodyByName(f"{robot.legs[leg]}_wheel_link")
        tire = plant.GetCollisionGeometriesForBody(wheel)[0]
        pairs = [pp for pp in query.ComputePointPairPenetration()
                 if {tire, ground} == {pp.id_A, pp.id_B}]
        if not pairs:
            results.append((0.0, None, p_cp[leg] + [0.0, 0.0, z]))
            continue
        pp = pairs[0]
        mid = 0.5 * (pp.p_WCa + pp.p_WCb)
        results.append((pp.depth, mid, p_cp[leg] + [0.0, 0.0, z]))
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


class TireContactPointTest(unittest.TestCase):
    """The tire collision geometry touches flat ground where Eq. 4.4 puts the contact point."""

    DEPTH = 5e-4  # m, push the Eq. 4.4 point this far into the ground and measure

    def test_contact_point_over_the_abad_range(self):
        robot = RobotModel.load(ROBOT)
        lo, hi = robot.leg_position_limits
        worst_depth, worst_xy = 0.0, 0.0
        for roll in np.linspace(lo[1, 0], hi[1, 0], 9):
            q_stance, _ = kinematics.inverse_kinematics(robot.leg_geometry, robot.default_stance())
            q_leg = np.array([roll, q_stance[1, 1], q_stance[1, 2]])
            for depth, mid, p_expected in tire_ground_contact(robot, q_leg, self.DEPTH):
                self.assertIsNotNone(mid, f"no tire contact at abad {roll:.2f}")
                worst_depth = max(worst_depth, abs(depth - self.DEPTH))
                worst_xy = max(worst_xy, float(np.linalg.norm(mid[:2] - p_expected[:2])))
        # Polygonal hull of the torus (96 segments): sag a_end (1 - cos(pi / 96)) = 0.03 mm,
        # along-track offset up to a_end sin(pi / 96) = 1.6 mm. README states the figures.
        print(f"\ntire vs Eq. 4.4: depth error {worst_depth * 1e3:.3f} mm, contact xy offset {worst_xy * 1e3:.2f} mm")
        self.assertLess(worst_depth, 1e-4)
        self.assertLess(worst_xy, 2.5e-3)


if __name__ == "__main__":
    unittest.main()
