"""Driving assistant (thesis 5.3): the utility against Figure 5.7's shape, Eq. 5.37-5.40 at utility 0
and 1, the filter, the config's checks, the whole tick in closed form (legs bent by inverse kinematics)
and the LeafSystem in a small diagram (state in the Context)."""

from __future__ import annotations

import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.locomotion_config import AssistantConfig, PlannerConfig
from hybrid_drake.config.scenario import GAIT_NAMES
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import POSITION, RPY, initial_estimate
from hybrid_drake.model.kinematics import LegGeometry, inverse_kinematics, touchdown_point
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.contact_planner import gait_target, pack_gait_config, pack_gaits
from hybrid_drake.planning.driving_assistant import (
    STATE_SIZE,
    AssistantLog,
    DrivingAssistant,
    assistant_tick,
    gait_period,
    leg_utility,
    low_pass_gain,
    pack_assistant_config,
    phase_fractions,
    stance_velocity,
)
from hybrid_drake.planning.footstep_kernels import pack_leg_geometry, shoulders
from hybrid_drake.planning.trajectory_contact_system import PLANNER_STATE_SIZE, planner_tick

CFG = AssistantConfig()
TROT = float(GAIT_NAMES.index("trot"))


def tick(cfg: AssistantConfig, pcfg: PlannerConfig, geom: LegGeometry, state: np.ndarray, est: np.ndarray,
         q: np.ndarray, plan: np.ndarray, cmd: np.ndarray, n: int = 10, dt: float = 1 / 80,
         plain_z: float = 0.06) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """assistant_tick with the configs packed as DrivingAssistant packs them."""
    return assistant_tick(pack_assistant_config(cfg), pack_gait_config(pcfg), pack_gaits(), pack_leg_geometry(geom),
                          float(geom.r), float(geom.b_end), np.ascontiguousarray(shoulders(geom), dtype=float), state,
                          est, q, plan, cmd, n, dt, plain_z)


def _trot_command() -> np.ndarray:
    cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    cmd.gait, cmd.gait_character = TROT, 0.5
    return cmd[:].copy()


class UtilityTest(unittest.TestCase):
    def test_one_at_zero_error(self):
        self.assertEqual(float(leg_utility(0.0, 0.0, CFG.sigma_x, CFG.sigma_y)), 1.0)

    def test_figure_5_7_shape(self):
        # Errors across the rolling direction cost more than the same error along it ...
        sx, sy = CFG.sigma_x, CFG.sigma_y
        for e in (0.005, 0.02, 0.05):
            self.assertLess(leg_utility(0.0, e, sx, sy), leg_utility(e, 0.0, sx, sy))
        # ... the utility falls monotonically with either error, symmetric in sign, and stays in (0, 1].
        e = np.linspace(0.0, 0.3, 50)
        along, across = [leg_utility(x, 0.0, sx, sy) for x in e], [leg_utility(0.0, y, sx, sy) for y in e]
        for ux in (np.array(along), np.array(across)):
            self.assertTrue(np.all(np.diff(ux) <= 0.0) and np.all(ux > 0.0) and np.all(ux <= 1.0))
        self.assertAlmostEqual(float(leg_utility(-0.03, 0.01, 0.05, 0.02)), float(leg_utility(0.03, -0.01, 0.05, 0.02)))
        # Eq. 5.36 at one sigma along each axis: exp(-1/2).
        self.assertAlmostEqual(float(leg_utility(CFG.sigma_x, 0.0, CFG.sigma_x, CFG.sigma_y)), np.exp(-0.5))

    def test_config_sigma_x_larger_than_sigma_y(self):
        self.assertEqual(CFG.check(), [])
        self.assertIn("sigma_x", [k for k, _ in AssistantConfig(sigma_x=0.01, sigma_y=0.02).check()])
        self.assertIn("k_p", [k for k, _ in AssistantConfig(k_p=float("nan")).check()])


class DynamicVariablesTest(unittest.TestCase):
    stance_gait = np.array([0.5, 0.5, 0.4, 0.6])

    def test_eq_5_39_5_40_at_utility_one(self):
        for stance in self.stance_gait:
            self.assertEqual(phase_fractions(1.0, stance), (1.0, 0.0))  # no swing
        self.assertAlmostEqual(gait_period(1.0, 0.8, 0.25, True), 0.8)  # printed: T = mean(u) T^gait
        self.assertAlmostEqual(gait_period(1.0, 0.8, 0.25, False), 0.25)  # prose: highest frequency, T_minimum

    def test_eq_5_39_5_40_at_utility_zero(self):
        for stance in self.stance_gait:
            self.assertEqual(phase_fractions(0.0, stance), (stance, 1.0 - stance))  # the gait's own
        self.assertAlmostEqual(gait_period(0.0, 0.8, 0.25, True), 0.25)  # clamped at T_minimum
        self.assertAlmostEqual(gait_period(0.0, 0.8, 0.25, False), 0.8)  # the gait's own period

    def test_period_between_the_ends(self):
        self.assertAlmostEqual(gait_period(0.5, 0.8, 0.25, True), 0.4)
        self.assertAlmostEqual(gait_period(0.5, 0.8, 0.25, False), 0.4)
        self.assertAlmostEqual(gait_period(0.9, 0.8, 0.25, False), 0.25)
        self.assertIn("period_rule", [k for k, _ in AssistantConfig(period_rule="fast").check()])

    def test_fractions_sum_to_one_and_period_never_below_minimum(self):
        for u in np.random.default_rng(0).uniform(0.0, 1.0, 200):
            for printed in (True, False):
                self.assertGreaterEqual(gait_period(u, 0.8, CFG.period_min, printed), CFG.period_min)
            for stance in self.stance_gait:
                phi_c, phi_s = phase_fractions(u, stance)
                self.assertAlmostEqual(phi_c + phi_s, 1.0, places=15)
                self.assertTrue(stance <= phi_c <= 1.0)  # utility only lengthens contact (Eq. 5.39)

    def test_stance_correction_along_rolling_direction_only(self):
        rot = rotation_rpy(np.array([0.0, 0.0, np.pi / 2]))  # body x along G's y
        v = stance_velocity(0.02, rot, 2.0, 0.0, np.zeros(3), False)
        np.testing.assert_allclose(v, [0.0, 0.04, 0.0], atol=1e-12)

    def test_turn_rolling_is_the_differential_of_omega_x_r(self):
        geom = RobotModel.load("wheeled_mini_cheetah").leg_geometry
        p_sh = shoulders(geom)
        for rpy in (np.zeros(3), np.array([0.0, 0.0, np.pi / 2])):  # the second: body x along G's y
            rot = rotation_rpy(rpy)
            for p in p_sh:
                v = stance_velocity(0.0, rot, 2.0, 0.3, rot @ p, True)
                # (omega x r)_x = -omega y in B: right legs faster; along the body's x only (the wheel
                # cannot roll sideways), in G.
                np.testing.assert_allclose(v, rot @ [-0.3 * p[1], 0.0, 0.0], atol=1e-12)
                self.assertFalse(stance_velocity(0.0, rot, 2.0, 0.3, rot @ p, False).any())  # option off


class FilterTest(unittest.TestCase):
    def test_step_response(self):
        tau, dt = 0.05, 1.0 / 80.0
        alpha, y, k = low_pass_gain(dt, tau), 0.0, 16
        for _ in range(k):
            y += alpha * (1.0 - y)  # Eq. 5.35's f as assistant_tick applies it
        self.assertAlmostEqual(y, 1.0 - np.exp(-k * dt / tau), places=12)  # exact first-order step
        self.assertAlmostEqual(low_pass_gain(dt, 1e-9), 1.0)  # no lag
        self.assertAlmostEqual(low_pass_gain(dt, 1e9), 0.0)


class PlannerInputTest(unittest.TestCase):
    def test_period_changes_rate_not_phase(self):
        cfg, est = PlannerConfig(), initial_estimate()
        cmd = _trot_command()
        state, _ = planner_tick(cfg, 10, 0.32, np.zeros(PLANNER_STATE_SIZE), cmd, est, 1 / 80, 0.0)
        fast = np.array([0.25, 0.5, 0.5, 0.5, 0.5])
        a, _ = planner_tick(cfg, 10, 0.32, state, cmd, est, 1 / 80, 0.0125, fast)
        b, plan = planner_tick(cfg, 10, 0.32, a, cmd, est, 1 / 80, 0.025, np.array([0.4, 0.5, 0.5, 0.5, 0.5]))
        self.assertAlmostEqual(a[7] - state[7], 0.0125 / 0.25)  # phase rate 1 / T of the assistant's T
        self.assertAlmostEqual(b[7] - a[7], 0.0125 / 0.4)
        self.assertAlmostEqual(plan.dt, 0.04)


class SteppingHandoverTest(unittest.TestCase):
    def test_stepping_command_runs_the_plain_gait(self):
        robot, pcfg = RobotModel.load("wheeled_mini_cheetah"), PlannerConfig()
        est = initial_estimate()
        _, plan = planner_tick(pcfg, 10, 0.32, np.zeros(PLANNER_STATE_SIZE), np.zeros(MODIFIED_COMMAND_SIZE), est,
                               1 / 80, 0.0)
        cmd = ModifiedCommand(_trot_command())
        cmd.v_step_x = 0.3
        _, command, gait, _ = tick(CFG, pcfg, robot.leg_geometry, np.zeros(STATE_SIZE), est,
                                   np.tile([0.0, -0.8, 1.6], 4), plan.pack(), cmd[:])
        target = gait_target(pack_gait_config(pcfg), pack_gaits(), TROT, 0.5)
        np.testing.assert_allclose(gait, np.concatenate([[target[8]], target[4:8]]))
        np.testing.assert_allclose(command, np.concatenate([np.full(4, 0.06), np.zeros(12)]))


def _plan_all_contact(n: int = 10) -> np.ndarray:
    """A trot plan with every leg in contact now (what the assistant makes of utility 1)."""
    est = initial_estimate()
    _, plan = planner_tick(PlannerConfig(), n, 0.32, np.zeros(PLANNER_STATE_SIZE), _trot_command(), est, 1 / 80, 0.0)
    plan.contact = np.ones(4)
    return plan.pack()


class LegBendTest(unittest.TestCase):
    """Eq. 5.35 in closed form: the body moves over wheels that stay (inverse kinematics puts them),
    and the utility sees how far each leg is bent from its stance."""

    @classmethod
    def setUpClass(cls):
        cls.geom = RobotModel.load("wheeled_mini_cheetah").leg_geometry
        cls.q0 = np.tile([0.0, -0.8, 1.6], 4)
        cls.feet_b = touchdown_point(cls.geom, cls.q0.reshape(4, 3)) + cls.geom.hip_offsets

    def run_ticks(self, body_path, feet_g, seconds: float = 0.4, yaw: float = 0.0):
        """Ticks at 80 Hz; body_path(t) -> body position (3,); feet_g(t, p) -> feet in G (4, 3) or None
        (they move with the body); the body turned by yaw. Returns the last log (17)."""
        pcfg, plan, cmd = PlannerConfig(), _plan_all_contact(), _trot_command()
        state, est, log = np.zeros(STATE_SIZE), initial_estimate(), None
        rot = rotation_rpy(np.array([0.0, 0.0, yaw]))
        for k in range(int(seconds * 80)):
            t = k / 80
            est[POSITION], est[RPY] = body_path(t), (0.0, 0.0, yaw)
            feet = feet_g(t, est[POSITION])
            q = self.q0 if feet is None else inverse_kinematics(self.geom, (feet - est[POSITION]) @ rot
                                                               - self.geom.hip_offsets)[0].ravel()
            state, _, _, log = tick(CFG, pcfg, self.geom, state, est, q, plan, cmd)
            # Eq. 5.38 and the shortest swing, on every tick's log.
            u, z = log[AssistantLog.utility:AssistantLog.utility + 4], log[AssistantLog.z_apex:AssistantLog.z_apex + 4]
            np.testing.assert_allclose(z, CFG.swing_height * (1.0 - u), atol=1e-15)
            phi_s = log[AssistantLog.phi_cbar:AssistantLog.phi_cbar + 4]
            self.assertTrue(np.all((phi_s == 0.0) | (phi_s * log[AssistantLog.period] >= CFG.min_swing_s)))
        return log

    def push(self, d: np.ndarray, yaw: float = 0.0):
        """The body (turned by yaw) moves by d (G) within 0.1 s, then stays; the wheels stay where they were."""
        start = np.array([0.0, 0.0, 0.32])
        feet = start + self.feet_b @ rotation_rpy(np.array([0.0, 0.0, yaw])).T
        path = lambda t: start + d * min(1.0, t / 0.1)  # noqa: E731
        return self.run_ticks(path, lambda t, p: feet, yaw=yaw)

    def test_driving_bends_no_leg(self):
        log = self.run_ticks(lambda t: np.array([1.5 * t, 0.0, 0.32]), lambda t, p: None, seconds=1.0)
        np.testing.assert_allclose(log[:4], 1.0, atol=1e-9)  # body and wheels move together
        np.testing.assert_allclose(log[8:12], 1.0)  # no swing (Eq. 5.39)

    def test_push_across_costs_more_than_along(self):
        along, across = self.push(np.array([0.03, 0.0, 0.0])), self.push(np.array([0.0, 0.03, 0.0]))
        self.assertTrue(np.all(across[:4] < along[:4]))  # Figure 5.7 in closed loop
        # 3 cm sideways (0.3 s later, 2.2 cm of it left after the relaxation): every leg swings ...
        self.assertTrue(np.all(across[:4] < 0.6))
        self.assertTrue(np.all(across[8:12] < 1.0))
        self.assertTrue(np.all(across[4:8] > 0.4 * CFG.swing_height))  # ... and high (Eq. 5.38)
        self.assertTrue(np.all(along[:4] > 0.9))  # 3 cm along the wheels: no swing
        np.testing.assert_allclose(along[8:12], 1.0)

    def test_the_bend_is_judged_in_the_body_frame(self):
        """Eq. 5.35 rotates the error into B: the same pushes with the body turned by 90 degrees (its x along
        G's y) cost the same utilities."""
        along, across = self.push(np.array([0.03, 0.0, 0.0])), self.push(np.array([0.0, 0.03, 0.0]))
        turned_along = self.push(np.array([0.0, 0.03, 0.0]), yaw=np.pi / 2)
        turned_across = self.push(np.array([-0.03, 0.0, 0.0]), yaw=np.pi / 2)  # G's -x is the body's y
        np.testing.assert_allclose(turned_along[:4], along[:4], atol=1e-9)
        np.testing.assert_allclose(turned_across[:4], across[:4], atol=1e-9)
        self.assertTrue(np.all(turned_across[:4] < turned_along[:4]))

    def test_stuck_wheel_only_that_leg(self):
        start = np.array([0.0, 0.0, 0.32])
        stuck = lambda t, p: np.vstack([start[None, :] + self.feet_b[:1], p + self.feet_b[1:]])  # noqa: E731
        log = self.run_ticks(lambda t: start + [0.5 * t, 0.0, 0.0], stuck, seconds=0.4)
        self.assertLess(log[0], 0.5)  # FR bent backwards by the 0.2 m the body drove on
        self.assertGreater(log[4], 0.06)  # it swings higher than the plain gait's 6 cm
        np.testing.assert_allclose(log[1:4], 1.0, atol=1e-6)  # the others drive on, no swing
        np.testing.assert_allclose(log[9:12], 1.0)


class DrivingAssistantSystemTest(unittest.TestCase):
    def test_state_in_context(self):
        robot, n = RobotModel.load("wheeled_mini_cheetah"), 10
        runs = []
        for _ in range(2):
            builder = DiagramBuilder()
            system = builder.AddSystem(DrivingAssistant(CFG, PlannerConfig(), robot.leg_geometry, n, 80.0))
            est = initial_estimate()
            est[POSITION], est[RPY] = [0.0, 0.0, 0.32], [0.0, 0.0, 0.0]
            for port, value in (("estimated_state", est), ("leg_joint_position", np.tile([0.0, -0.8, 1.6], 4)),
                                ("body_plan", _plan_all_contact(n)), ("modified_command", _trot_command())):
                src = builder.AddSystem(ConstantVectorSource(value))
                builder.Connect(src.get_output_port(), system.GetInputPort(port))
            builder.ExportOutput(system.GetOutputPort("assistant_log"), "log")
            diagram = builder.Build()
            sim = Simulator(diagram)
            sim.AdvanceTo(0.3)
            runs.append(diagram.GetOutputPort("log").Eval(sim.get_context()).copy())
        np.testing.assert_array_equal(runs[0], runs[1])
        a = runs[0]
        self.assertEqual(a.shape, (17,))
        np.testing.assert_allclose(a[:4], 1.0)  # a robot at rest bends no leg
        np.testing.assert_allclose(a[8:12], 1.0)
        self.assertGreaterEqual(a[16], CFG.period_min)


if __name__ == "__main__":
    unittest.main()
