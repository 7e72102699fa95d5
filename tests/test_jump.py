"""Driving-jumping (thesis 5.1.2, 5.1.3, 5.2.3; issue #12): the plain functions of
planning/jump_planner.py, the MPC's shrinking horizon and the jump metrics (the flight swing: test_footstep.py)."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.app import jump_metrics as jm
from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.config.locomotion_config import PlannerConfig
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import initial_estimate
from hybrid_drake.planning import jump_planner as jp
from hybrid_drake.planning.trajectory_contact_system import PLANNER_STATE_SIZE, planner_tick


class AccelerationTest(unittest.TestCase):
    def test_eq_5_16_reaches_the_target_by_t_acc(self):
        # With k_J = 1 the constant a_J brings h from h0 (moving at v0) to h_cmd at t_acc: integrate it.
        cfg = JumpConfig(k_j=1.0)
        h0, v0, s = 0.27, 0.3, 0.05
        a = jp.jump_acceleration(cfg, 0.4, h0, v0, s, 1e-3)
        tau = cfg.t_acc - s
        self.assertAlmostEqual(h0 + v0 * tau + 0.5 * a * tau**2, 0.4, places=12)

    def test_gain_scales_and_bounds_hold(self):
        cfg = JumpConfig(k_j=0.5)
        full = jp.jump_acceleration(JumpConfig(k_j=1.0), 0.3, 0.27, 0.0, 0.0, 1e-3)
        self.assertAlmostEqual(jp.jump_acceleration(cfg, 0.3, 0.27, 0.0, 0.0, 1e-3), 0.5 * full)
        self.assertEqual(jp.jump_acceleration(cfg, 5.0, 0.27, 0.0, 0.199, 1e-3), cfg.a_max)  # saturated
        self.assertEqual(jp.jump_acceleration(cfg, 0.0, 0.5, 2.0, 0.1, 1e-3), -jp.GRAVITY)  # legs only push
        self.assertTrue(np.isfinite(jp.jump_acceleration(cfg, 0.4, 0.3, 0.0, cfg.t_acc, 0.0125)))

    def test_acceleration_target_gives_the_apex(self):
        # Even acceleration over d in t_acc, then the ballistic climb v^2 / 2g: the apex is the asked rise.
        cfg = JumpConfig()
        for rise in (0.05, 0.15, 0.25):
            d = jp.acceleration_target(cfg, rise)
            v = 2.0 * d / cfg.t_acc
            self.assertAlmostEqual(d + v * v / (2.0 * jp.GRAVITY), rise, places=12)


class TiltTest(unittest.TestCase):
    def test_splines_meet_at_t_tilt_and_end_level(self):
        cfg = JumpConfig()
        eps = 1e-7
        before, after = jp.tilt(cfg, cfg.t_tilt - eps), jp.tilt(cfg, cfg.t_tilt + eps)
        self.assertAlmostEqual(before[0], cfg.theta_tilt, places=6)
        self.assertAlmostEqual(after[0], cfg.theta_tilt, places=6)
        self.assertAlmostEqual(before[1], 0.0, places=5)
        self.assertAlmostEqual(after[1], 0.0, places=5)
        self.assertEqual(jp.tilt(cfg, 0.0), (0.0, 0.0, 0.0))
        self.assertAlmostEqual(jp.tilt(cfg, cfg.duration_s - eps)[0], 0.0, places=6)

    def test_rate_is_the_derivative(self):
        # Central finite differences of the angle and rate against the spline's own derivatives.
        cfg = JumpConfig()
        h = 1e-6
        for t in np.linspace(0.01, cfg.duration_s - 0.01, 17):
            if abs(t - cfg.t_tilt) < 1e-3:
                continue
            th, dth, ddth = jp.tilt(cfg, t)
            self.assertAlmostEqual((jp.tilt(cfg, t + h)[0] - jp.tilt(cfg, t - h)[0]) / (2 * h), dth, places=5)
            self.assertAlmostEqual((jp.tilt(cfg, t + h)[1] - jp.tilt(cfg, t - h)[1]) / (2 * h), ddth, places=3)


class ContactTest(unittest.TestCase):
    def test_front_leaves_first_and_horizon_shrinks(self):
        cfg = JumpConfig()
        durations = jp.contact_durations(cfg)
        np.testing.assert_array_equal(durations, [cfg.contact_front_s] * 2 + [cfg.contact_hind_s] * 2)
        self.assertLessEqual(durations[0], durations[2])  # 5.1.3: t_c^front <= t_c^hind
        n, dt = 10, cfg.duration_s / 10
        s_ref, active = jp.jump_contact_trajectory(cfg, 0.0, dt, n)
        self.assertEqual(active, n)
        # Brute force: leg i in contact on row k iff k dt < t_c^i.
        for k in range(n):
            np.testing.assert_array_equal(s_ref[k], (k * dt < durations).astype(float))
        s_ref, active = jp.jump_contact_trajectory(cfg, 3.5 * dt, dt, n)
        self.assertEqual(active, 7)  # rows starting at 3.5 dt .. 9.5 dt are inside T_J = 10 dt
        self.assertTrue(np.all(s_ref[7:] == jp.OUTSIDE))

    def test_sub_phases(self):
        cfg = JumpConfig()
        contact, phase, stance, swing = jp.jump_contact(cfg, 0.19)
        np.testing.assert_array_equal(contact, [0, 0, 1, 1])
        np.testing.assert_allclose(stance + swing, cfg.duration_s)
        self.assertAlmostEqual(phase[2], 0.19 / cfg.contact_hind_s)
        self.assertAlmostEqual(phase[0], (0.19 - cfg.contact_front_s) / (cfg.duration_s - cfg.contact_front_s))


class PlanTest(unittest.TestCase):
    def test_plan_follows_eq_5_21(self):
        cfg = JumpConfig()
        est = initial_estimate()
        est[2], est[5] = 0.27, 0.0
        plan = jp.jump_plan(cfg, 10, est, 0.0, 0.37, 0.0, np.array([1.0, 0.0, 0.0]), np.zeros(3), 3.0, 0.0125)
        self.assertEqual(plan.behavior, 1.0)
        dt = plan.dt
        a = jp.jump_acceleration(cfg, 0.37, 0.27, 0.0, 0.0, 0.0125)
        # Brute force integration of Eq. 5.21 in small steps.
        z, vz, t = 0.27, 0.0, 0.0
        h = dt / 1000
        for k in range(10):
            for _ in range(1000):
                acc = a if t < cfg.t_acc else -jp.GRAVITY
                z, vz, t = z + vz * h + 0.5 * acc * h * h, vz + acc * h, t + h
            self.assertAlmostEqual(plan.x_ref[k, 5], z, places=4)
            self.assertAlmostEqual(plan.x_ref[k, 11], vz, places=3)
            self.assertAlmostEqual(plan.x_ref[k, 3], (k + 1) * dt, places=9)  # v_d only in xy (Eq. 5.18)
        np.testing.assert_allclose(plan.v_step, 0.0)


class PlannerTickTest(unittest.TestCase):
    def test_a_jump_request_runs_through_the_phases_once(self):
        cfg, jcfg = PlannerConfig(), JumpConfig()
        est = initial_estimate()
        est[2] = 0.32
        cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
        cmd.v_drive_x, cmd.jump_time = 1.0, -1.0
        state = np.zeros(PLANNER_STATE_SIZE)
        dt = 1.0 / 80.0
        behaviors = []
        for k in range(200):
            t = k * dt
            if k == 10:
                cmd.behavior, cmd.jump_time, cmd.jump_height = 1.0, t, 0.15
            state, plan = planner_tick(cfg, 10, 0.32, state, cmd[:], est, dt, t, None, jcfg)
            self.assertTrue(np.all(np.isfinite(plan.pack())))
            behaviors.append(plan.behavior)
        b = np.array(behaviors)
        self.assertEqual(int(np.sum(np.diff((b > 0.5).astype(int)) == 1)), 1)  # one jump, not repeated
        self.assertIn(2.0, b)  # landing phase (the estimate never lands: the timeout ends it)
        self.assertEqual(b[-1], 0.0)


class MetricsTest(unittest.TestCase):
    def test_box_distance_and_windows(self):
        c, s = np.array([1.0, 0.0, 0.05]), np.array([0.1, 2.0, 0.1])
        pts = np.array([[1.0, 0.0, 0.3], [0.8, 0.0, 0.05], [1.0, 0.0, 0.05]])
        np.testing.assert_allclose(jm.box_distance(pts, c, s), [0.2, 0.15, 0.0])
        t = np.arange(10.0)
        self.assertEqual(jm.jump_windows(t, np.array([0, 0, 1, 1, 2, 1, 0, 0, 1, 1.0])), [(2, 6), (8, 10)])
        self.assertIsNone(jm.min_clearance(np.zeros((2, 4, 3)), 0.05, []))


if __name__ == "__main__":
    unittest.main()


class TriggerTest(unittest.TestCase):
    """JumpTrigger.decide on synthetic profiles (planning/jump_trigger.py)."""

    def setUp(self):
        from hybrid_drake.planning import jump_trigger as jt

        self.jt = jt
        self.cfg = JumpConfig(trigger=True)
        self.d = self.cfg.profile_start + self.cfg.profile_resolution * np.arange(self.cfg.profile_samples)

    def profile(self, start: float, depth: float, height: float) -> np.ndarray:
        return np.where((self.d >= start) & (self.d < start + depth), height, 0.0)

    def test_box_within_reach_jumps_at_the_right_distance(self):
        v = 1.5
        lead = v * self.jt.apex_time(self.cfg, 0.2) + self.cfg.trigger_lead
        far = self.profile(lead + 0.3, 0.1, 0.1)
        self.assertIsNone(self.jt.decide(self.cfg, far, self.d, v))  # seen, too early
        near = self.profile(lead - 0.1, 0.1, 0.1)  # middle at lead - 0.05
        h = self.jt.decide(self.cfg, near, self.d, v)
        self.assertAlmostEqual(h, min(0.1 + self.cfg.trigger_height_margin, self.cfg.h_max))

    def test_small_bump_and_wall_do_not_jump(self):
        self.assertIsNone(self.jt.decide(self.cfg, self.profile(0.6, 0.15, 0.015), self.d, 1.5))
        self.assertIsNone(self.jt.decide(self.cfg, self.profile(0.6, 0.15, 0.4), self.d, 1.5))
        self.assertIsNone(self.jt.decide(self.cfg, self.profile(0.6, 0.1, 0.1), self.d, 0.0))  # standing

    def test_step_has_no_end(self):
        step = np.where(self.d >= 0.3, 0.08, 0.0)  # landing point 0.55 m ahead: within v t_apex + lead
        self.assertEqual(self.jt.find_obstacle(self.cfg, step, self.d)[2], float("inf"))
        self.assertIsNotNone(self.jt.decide(self.cfg, step, self.d, 1.0))


class ShrinkingHorizonTest(unittest.TestCase):
    """The MPC drops the rows past a jump's horizon (S_ref -1): they cannot change the forces, and
    the result is that of an MPC built with the shorter horizon."""

    def test_dropped_rows_do_not_count(self):
        from hybrid_drake.config.locomotion_config import MpcConfig
        from hybrid_drake.control.mpc import MpcSolver
        from hybrid_drake.control.mpc_bench import _trot_inputs
        from hybrid_drake.model.robot_model import RobotModel

        robot = RobotModel.load("wheeled_mini_cheetah")
        x0, x_ref, p_ref, s_ref, dt = _trot_inputs(robot, 10, 0.13)
        s_short = s_ref.copy()
        s_short[6:] = jp.OUTSIDE
        long_solver = MpcSolver(robot, MpcConfig(horizon_steps=10))
        a = long_solver.solve(x0, x_ref, p_ref, s_short, dt)
        x_other = x_ref.copy()
        x_other[6:, 5] += 0.3  # a different reference past the horizon
        b = long_solver.solve(x0, x_other, p_ref, s_short, dt)
        self.assertTrue(a.ok and b.ok)
        np.testing.assert_allclose(a.forces, b.forces, atol=1e-9)
        short = MpcSolver(robot, MpcConfig(horizon_steps=6)).solve(x0, x_ref[:6], p_ref[:6], s_ref[:6], dt)
        np.testing.assert_allclose(a.forces[:6], short.forces, atol=0.05)  # N, OSQP's tolerance
        np.testing.assert_allclose(a.forces[6:], 0.0)


class ConfigTest(unittest.TestCase):
    def test_ordering_is_checked(self):
        keys = {k for k, _ in JumpConfig(t_tilt=0.25, t_acc=0.2).check()}
        self.assertIn("t_tilt", keys)
        keys = {k for k, _ in JumpConfig(contact_front_s=0.2, contact_hind_s=0.15).check()}
        self.assertIn("contact_front_s", keys)
        self.assertEqual(JumpConfig().check(), [])
        self.assertIn("k_j", {k for k, _ in JumpConfig(k_j=float("nan")).check()})


class RayCastTest(unittest.TestCase):
    def test_against_brute_force_on_a_rotated_box(self):
        from hybrid_drake.model.rotations import rotation_rpy
        from hybrid_drake.sim.terrain_sensor import ray_box_heights

        R = rotation_rpy(np.array([0.1, -0.2, 0.7]))
        p, half = np.array([1.0, 0.2, 0.05]), np.array([0.1, 0.3, 0.05])
        rng = np.random.default_rng(3)
        origins = np.column_stack([rng.uniform(0.6, 1.4, 200), rng.uniform(-0.3, 0.7, 200), np.full(200, 2.0)])
        got = ray_box_heights(origins, R, p, half)
        zs = np.linspace(2.0, -0.5, 25001)  # march down each ray in 0.1 mm steps
        for o, h in zip(origins, got, strict=True):
            pts = np.column_stack([np.full_like(zs, o[0]), np.full_like(zs, o[1]), zs])
            inside = np.all(np.abs((pts - p) @ R) <= half, axis=1)
            if inside.any():
                self.assertAlmostEqual(h, zs[np.argmax(inside)], delta=2e-4)
            else:
                self.assertEqual(h, -np.inf)

    def test_axis_aligned_top(self):
        from hybrid_drake.sim.terrain_sensor import ray_box_heights

        h = ray_box_heights(np.array([[2.6, 0.0, 2.0], [2.8, 0.0, 2.0]]), np.eye(3), np.array([2.6, 0.0, 0.05]),
                            np.array([0.05, 0.75, 0.05]))
        self.assertAlmostEqual(h[0], 0.1)
        self.assertEqual(h[1], -np.inf)
