"""Command timeline, input modifier (Eq. 5.1-5.5), stand-up/hold targets, wheel PLL, pushes."""

from __future__ import annotations

import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.controller_config import InputModifierConfig, StandHoldConfig
from hybrid_drake.config.scenario import CommandEntry, Disturbance, PoseOffset
from hybrid_drake.control.stand_hold import StandHold, gravity_feedforward, smoothstep
from hybrid_drake.model import kinematics
from hybrid_drake.model.commands import GAIT_NAMES, MODIFIED_COMMAND_SIZE, ModifiedCommand, UserCommand
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.command_source import command_at, timeline_trajectory
from hybrid_drake.planning.input_modifier import (
    InputModifier,
    filter_velocity,
    landing_acceleration,
    modify,
    pack_modifier_config,
    step_offset,
)
from hybrid_drake.sim.disturbances import wrench_at
from hybrid_drake.sim.wheel_pll import pll_step

TIMELINE = [
    CommandEntry(t=0.0, behavior="drive_step", gait="trot", drive_velocity=[0.5, 0.0]),
    CommandEntry(t=1.0, drive_velocity=[1.5, 0.0], yaw_rate=0.2),
    CommandEntry(t=2.0, behavior="jump", jump_height=0.2, pose_offset=PoseOffset(height=-0.03)),
]


class TimelineTest(unittest.TestCase):
    def test_entries_change_only_their_keys(self):
        c = UserCommand(command_at(TIMELINE, 1.5))
        self.assertEqual(c.drive_vx, 1.5)
        self.assertEqual(c.yaw_rate, 0.2)
        self.assertEqual(GAIT_NAMES[int(c.gait)], "trot")  # set at t = 0, kept
        self.assertEqual(c.jump_time, -1.0)
        c = UserCommand(command_at(TIMELINE, 2.5))
        self.assertEqual((c.behavior, c.jump_time, c.jump_height, c.height_off), (1, 2.0, 0.2, -0.03))

    def test_trajectory_matches_the_pure_function(self):
        traj = timeline_trajectory(TIMELINE, 3.0)
        for t in (0.0, 0.5, 0.999, 1.0, 1.7, 2.0, 2.9, 3.5):
            np.testing.assert_array_equal(traj.value(t).ravel(), command_at(TIMELINE, t), err_msg=f"t={t}")


class InputModifierTest(unittest.TestCase):
    cfg = InputModifierConfig()

    def run_steps(self, user: np.ndarray, seconds: float, dt: float = 1 / 80) -> list[np.ndarray]:
        state, out, mc = np.zeros(MODIFIED_COMMAND_SIZE), [], pack_modifier_config(self.cfg)
        for _ in range(int(seconds / dt)):
            state = modify(mc, state, user, dt)
            out.append(state)
        return out

    def test_velocity_reaches_command_within_limits(self):
        user = UserCommand(command_at(TIMELINE, 1.5))
        traj = [ModifiedCommand(s) for s in self.run_steps(user[:], 3.0)]
        self.assertAlmostEqual(traj[-1].v_drive_x, 1.5, places=3)
        self.assertAlmostEqual(traj[-1].v_yaw, 0.2, places=3)
        accel = np.array([s.a_drive_x for s in traj])
        vel = np.array([s.v_drive_x for s in traj])
        self.assertLessEqual(np.max(np.abs(accel)), self.cfg.a_max_drive + 1e-12)
        self.assertLessEqual(np.max(np.diff(vel)) * 80, self.cfg.a_max_drive + 1e-9)
        self.assertTrue(np.all(vel <= 1.5 + 1e-12))  # no overshoot past the target

    def test_landing_is_jerk_limited_without_overshoot(self):
        dt, c = 1 / 80, self.cfg
        jerk_max = c.beta * c.a_max_drive / dt  # what the filter allows itself from rest
        for target in (0.05, 0.3, 1.0, 2.0, 3.0, -1.3, 10.0):
            a, v, vel, acc = 0.0, 0.0, [0.0], [0.0]
            for _ in range(int(4.0 / dt)):
                a, v = filter_velocity(a, v, target, c.v_max_drive, c.a_max_drive, c.err_scale_drive, c.beta, dt)
                vel.append(v)
                acc.append(a)
            vel, acc = np.array(vel), np.array(acc)
            goal = float(np.clip(target, -c.v_max_drive, c.v_max_drive))
            self.assertEqual(vel[-1], goal, target)  # lands exactly ...
            self.assertEqual(acc[-1], 0.0, target)  # ... at rest
            self.assertTrue(np.all(np.sign(goal) * (vel - goal) <= 1e-12), target)  # never past it
            # Jerk from the velocity alone (second difference), independent of the returned a.
            jerk = np.diff(np.diff(vel) / dt) / dt
            self.assertLessEqual(np.max(np.abs(jerk)), jerk_max * (1 + 1e-9), target)
            self.assertLessEqual(np.max(np.abs(np.diff(acc))) / dt, jerk_max * (1 + 1e-9), target)

    def test_landing_acceleration_covers_exactly_the_error(self):
        dt, jerk = 1 / 80, 16.0
        rng = np.random.default_rng(0)
        for error in np.concatenate([rng.uniform(0.0, 1.0, 50), [0.0, jerk * dt * dt, 3 * jerk * dt * dt]]):
            a0 = landing_acceleration(float(error), jerk, dt)
            steps = np.arange(a0, 0.0, -jerk * dt)  # a0, a0 - j dt, ... while positive
            self.assertAlmostEqual(float(np.sum(steps) * dt), error, places=12)
            more = np.arange(a0 * 1.001 + 1e-9, 0.0, -jerk * dt)
            self.assertGreater(float(np.sum(more) * dt), error)  # any more would pass the target

    def test_velocity_clamped_to_v_max(self):
        user = UserCommand(command_at(TIMELINE, 0.0))
        user.drive_vx = 10.0
        last = ModifiedCommand(self.run_steps(user[:], 6.0)[-1])
        self.assertAlmostEqual(last.v_drive_x, self.cfg.v_max_drive)

    def test_odd_in_the_command_and_passes_the_rest_through(self):
        """Every filtered axis is odd in its command (Eq. 5.1-5.5 have no preferred sign), each axis
        with its own limits, and the planner's fields arrive unchanged."""
        user = UserCommand(command_at(TIMELINE, 2.5))
        user.drive_vx, user.drive_vy, user.step_vx, user.step_vy, user.yaw_rate = 1.2, -0.4, 0.7, 0.2, -0.9
        user.roll_off, user.pitch_off, user.yaw_off, user.height_off = 0.1, -0.2, 0.3, -0.04
        user.gait, user.gait_character = GAIT_NAMES.index("pace"), 0.8
        mirrored = UserCommand(user[:].copy())
        for name in ("drive_vx", "drive_vy", "step_vx", "step_vy", "yaw_rate", "roll_off", "pitch_off", "yaw_off"):
            setattr(mirrored, name, -getattr(user, name))
        a, b = self.run_steps(user[:], 0.5), self.run_steps(mirrored[:], 0.5)
        odd = list(range(ModifiedCommand.get_fields().index("height_off")))  # the filtered and stepped values
        odd += [ModifiedCommand.get_fields().index(f) for f in ("roll_rate", "pitch_rate", "yaw_off_rate")]
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x[odd], -y[odd])
        last, c = ModifiedCommand(a[-1]), self.cfg
        self.assertLessEqual(abs(last.v_step_x - ModifiedCommand(a[-2]).v_step_x) * 80, c.a_max_step + 1e-12)
        self.assertLessEqual(abs(last.a_yaw), c.a_max_yaw)
        self.assertEqual(last.height_off, -0.04)  # 0.04 m at 0.15 m/s: there after 0.27 s
        self.assertEqual((last.gait, last.gait_character, last.behavior, last.jump_height, last.jump_time),
                         (user.gait, user.gait_character, user.behavior, user.jump_height, user.jump_time))

    def test_pose_offsets_move_at_the_pose_rate_and_land_exactly(self):
        off, rate = step_offset(0.0, -0.03, 0.15, 0.0125)
        self.assertAlmostEqual(rate, -0.15)
        prev = 0.0
        for _ in range(40):
            prev, _ = step_offset(prev, -0.03, 0.15, 0.0125)
        self.assertEqual(prev, -0.03)
        user = UserCommand(command_at(TIMELINE, 0.0))
        user.height_off, user.pitch_off = -0.5, 1.0  # beyond the posture limits
        last = ModifiedCommand(self.run_steps(user[:], 10.0)[-1])
        self.assertEqual(last.height_off, self.cfg.height_range[0])
        self.assertEqual(last.pitch_off, self.cfg.max_rpy[1])

    def test_leaf_system_matches_pure_function(self):
        builder = DiagramBuilder()
        src = builder.AddSystem(ConstantVectorSource(command_at(TIMELINE, 1.5)))
        im = builder.AddSystem(InputModifier(self.cfg, 80.0))
        builder.Connect(src.get_output_port(), im.get_input_port())
        diagram = builder.Build()
        sim = Simulator(diagram)
        sim.AdvanceTo(1.0)
        out = im.GetOutputPort("modified_command").Eval(im.GetMyContextFromRoot(sim.get_context()))
        expected = self.run_steps(command_at(TIMELINE, 1.5), 1.0 + 1 / 80 / 2)[-1]  # ticks at 0, 1/80, ..., 1.0
        np.testing.assert_allclose(out, expected, atol=1e-12)


class StandHoldTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.robot = RobotModel.load("wheeled_mini_cheetah")
        cls.hold = StandHold(cls.robot, StandHoldConfig(), 500.0)

    def test_smoothstep_ends(self):
        self.assertEqual(smoothstep(0.0), (0.0, 0.0))
        self.assertEqual(smoothstep(1.0), (1.0, 0.0))
        self.assertEqual(smoothstep(2.0)[0], 1.0)

    def test_ramp_starts_at_rest_and_ends_at_default_stance(self):
        rest = np.tile(self.robot.params.rest_pose, 4)
        cmd = np.zeros(MODIFIED_COMMAND_SIZE)
        ramp = self.hold.start_ramp(0.0, rest, cmd)
        desired, _ = self.hold.targets(0.0, ramp, cmd)
        np.testing.assert_allclose(desired[:16].reshape(4, 4)[:, :3].ravel(), rest)
        desired, tau = self.hold.targets(5.0, ramp, cmd)
        q = desired[:16].reshape(4, 4)[:, :3]
        p = kinematics.touchdown_point(self.robot.leg_geometry, q)
        np.testing.assert_allclose(p[:, 2], -self.robot.params.default_height, atol=1e-9)
        np.testing.assert_allclose(p[:, 0], 0.0, atol=1e-9)
        self.assertTrue(np.all(np.abs(tau) <= self.robot.effort_limits))

    def test_bad_input_never_leaves_as_nan_or_beyond_limits(self):
        rest = np.tile(self.robot.params.rest_pose, 4)
        cmd = np.full(MODIFIED_COMMAND_SIZE, np.nan)
        cmd[:10] = 1e6  # absurd accelerations and velocities
        ramp = self.hold.start_ramp(0.0, rest, cmd)
        for t in (0.5, 5.0):
            desired, tau = self.hold.targets(t, ramp, cmd)
            self.assertTrue(np.all(np.isfinite(desired)) and np.all(np.isfinite(tau)))
            self.assertTrue(np.all(np.abs(desired[16:]) <= self.robot.velocity_limits))
            self.assertTrue(np.all(np.abs(tau) <= self.robot.effort_limits))
        q = rest.copy()
        q[:3] = np.nan  # a NaN from the encoders when the ramp starts
        ramp = self.hold.start_ramp(0.0, q, np.zeros(MODIFIED_COMMAND_SIZE))
        np.testing.assert_array_equal(ramp[2:14], rest)
        desired, tau = self.hold.targets(0.5, ramp, np.zeros(MODIFIED_COMMAND_SIZE))
        self.assertTrue(np.all(np.isfinite(desired)) and np.all(np.isfinite(tau)))

    def test_goal_follows_the_height_command(self):
        rest = np.tile(self.robot.params.rest_pose, 4)
        cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
        ramp = self.hold.start_ramp(0.0, rest, cmd[:])
        self.assertIs(self.hold.update_goal(ramp, cmd[:]), ramp)  # unchanged command: nothing recomputed
        cmd.height_off, cmd.height_rate = -0.05, -0.15
        lowered = self.hold.update_goal(ramp, cmd[:])
        desired, _ = self.hold.targets(5.0, lowered, cmd[:])
        q = desired[:16].reshape(4, 4)[:, :3]
        p = kinematics.touchdown_point(self.robot.leg_geometry, q)
        np.testing.assert_allclose(p[:, 2], -(self.robot.params.default_height - 0.05), atol=1e-9)
        # Lowering: the stance Jacobian maps the joint rates to a downward wheel-to-hip rate.
        v = desired[16:].reshape(4, 4)[:, :3]
        J = kinematics.jacobian(self.robot.leg_geometry, q)
        np.testing.assert_allclose(np.einsum("lij,lj->li", J, v), np.tile([0.0, 0.0, 0.15], (4, 1)), atol=1e-9)

    def test_gravity_feedforward_balances_a_quarter_of_the_weight(self):
        g = self.robot.leg_geometry
        q, _ = kinematics.inverse_kinematics(g, self.robot.default_stance())
        tau = gravity_feedforward(g, q, self.robot.total_mass)
        # Virtual work: tau . dq + f . dp = 0 for any small joint motion.
        dq = np.array([0.01, -0.02, 0.015])
        dp = kinematics.touchdown_point(g, q + dq) - kinematics.touchdown_point(g, q)
        f = np.array([0.0, 0.0, self.robot.total_mass * 9.81 / 4])
        np.testing.assert_allclose(tau @ dq + dp @ f, 0.0, atol=2e-3)

    def test_wheel_speeds_roll_forward_and_turn(self):
        rest = np.tile(self.robot.params.rest_pose, 4)
        cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
        cmd.v_drive_x = 1.0
        ramp = self.hold.start_ramp(0.0, rest, cmd[:])
        w = self.hold.targets(5.0, ramp, cmd[:])[0][16 + 3::4]
        self.assertTrue(np.all(w < 0.0))  # negative joint rate rolls forward (axis -y)
        cmd.v_drive_x, cmd.v_yaw = 0.0, 1.0
        w = self.hold.targets(5.0, ramp, cmd[:])[0][16 + 3::4]
        self.assertTrue(w[0] < 0 < w[1] and w[2] < 0 < w[3])  # spinning CCW: right wheels roll forward, left back


class WheelPllTest(unittest.TestCase):
    def test_tracks_quantised_ramp(self):
        count = 2 * np.pi / 84
        dt, rate = 0.002, 20.0
        pos, vel = np.zeros(1), np.zeros(1)
        errs = []
        for k in range(2000):
            true = rate * k * dt
            pos, vel = pll_step(pos, vel, np.floor(np.array([true]) / count) * count, 100.0, dt)
            if k > 500:
                errs.append(vel[0] - rate)
        self.assertLess(abs(np.mean(errs)), 0.05)
        self.assertLess(np.std(errs), 2.0)


class PushesTest(unittest.TestCase):
    def test_wrench_is_on_only_during_its_window(self):
        pushes = [Disturbance(start=1.0, duration=0.1, force=[0.0, 60.0, 0.0])]
        self.assertEqual(wrench_at(pushes, 0.99)[4], 0.0)
        self.assertEqual(wrench_at(pushes, 1.05)[4], 60.0)
        self.assertEqual(wrench_at(pushes, 1.1)[4], 0.0)


if __name__ == "__main__":
    unittest.main()
