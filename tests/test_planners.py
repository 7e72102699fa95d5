"""Trajectory/contact planner (thesis 5.1.2, 5.1.3) and footstep planner (5.2)."""

from __future__ import annotations

import math
import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.locomotion_config import FootstepConfig, PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES, MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import EstimatedState, initial_estimate
from hybrid_drake.model.plan_ports import BodyPlan, FeetPlan
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.contact_planner import (
    advance_gait,
    contact_trajectory,
    gait_target,
    initial_gait_state,
    leg_phases,
)
from hybrid_drake.planning.footstep_planner import feet_command, landing_offset, shoulders
from hybrid_drake.planning.footstep_system import _LAND, FootstepPlanner, footstep_state_size, footstep_tick
from hybrid_drake.planning.swing_trajectory import f_swing
from hybrid_drake.planning.trajectory_contact_system import (
    PLANNER_STATE_SIZE,
    TrajectoryContactPlanner,
    planner_tick,
)
from hybrid_drake.planning.trajectory_planner import state_trajectory, update_track

PC, FC, N = PlannerConfig(), FootstepConfig(), 10


def gait(name: str, character: float = 0.5) -> np.ndarray:
    return gait_target(PC, GAIT_NAMES.index(name), character)


def command(name: str = "trot", drive: float = 0.0, step: float = 0.0, yaw_rate: float = 0.0) -> np.ndarray:
    c = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    c.gait, c.gait_character = GAIT_NAMES.index(name), 0.5
    c.v_drive_x, c.v_step_x, c.v_yaw = drive, step, yaw_rate
    return c[:]


def standing_estimate(p_sh: np.ndarray, height: float = 0.32) -> np.ndarray:
    est = EstimatedState(initial_estimate())
    est.z = height
    cps = p_sh.copy()
    cps[:, 2] = 0.0
    est[19:31] = cps.ravel()
    return est[:]


class ContactPlannerTest(unittest.TestCase):
    def test_trot_schedule_alternates_diagonals_over_one_cycle(self):
        target = gait("trot")
        s_ref, dt = contact_trajectory(PC, initial_gait_state(target), target, N)
        self.assertAlmostEqual(N * dt, target[8])
        np.testing.assert_array_equal(s_ref[:, 0], s_ref[:, 3])  # FR with HL
        np.testing.assert_array_equal(s_ref[:, 1], s_ref[:, 2])  # FL with HR
        np.testing.assert_array_equal(s_ref[:, 0], 1.0 - s_ref[:, 1])  # pairs alternate
        self.assertEqual(s_ref[:, 0].sum(), N / 2)

    def test_stand_is_all_contact(self):
        target = gait("stand")
        s_ref, _ = contact_trajectory(PC, initial_gait_state(target), target, N)
        self.assertTrue((s_ref == 1.0).all())

    def test_gait_change_mid_cycle_keeps_every_leg_phase_continuous(self):
        dt = 1.0 / 80.0
        state = initial_gait_state(gait("trot"))
        for _ in range(7):  # mid-cycle
            state = advance_gait(PC, state, gait("trot"), dt)
        prev_phi = (state[0] - state[1:5]) % 1.0
        prev_c, prev_sub, _, prev_swing = leg_phases(state)
        swing_ticks = np.where(prev_c < 0.5, np.inf, 0.0)  # swings under way at the start: length unknown
        for name, ticks in (("pace", 80), ("bound", 80), ("stand", 120), ("walk", 160)):
            for _ in range(ticks):
                state = advance_gait(PC, state, gait(name), dt)
                phi = (state[0] - state[1:5]) % 1.0
                step = (phi - prev_phi) % 1.0
                # Forward, and never faster than (1 + offset_rate) cycles per cycle: no jump.
                self.assertTrue((step > 0.0).all() and (step <= (1 + PC.offset_rate) * dt / 0.4 + 1e-9).all())
                c, sub, _, swing_s = leg_phases(state)
                # Inside a sub-phase the progress only grows; a switch starts the next one from ~0.
                # (Legs standing, now or a tick ago, have no sub-phase to keep: schedule_phase says -1.)
                cyclic = (swing_s > 0) & (prev_swing > 0)
                same = (c == prev_c) & cyclic
                self.assertTrue((sub[same] >= prev_sub[same] - 1e-9).all(), (name, sub, prev_sub))
                switched = (c != prev_c) & cyclic
                self.assertTrue((sub[switched] < 0.2).all() and (prev_sub[switched] > 0.8).all(), name)
                # Every swing is a full one: these gaits swing 0.2-0.24 s, and a moving offset speeds a
                # leg's phase up by at most 1 + offset_rate.
                ended = (c > 0.5) & (prev_c < 0.5)
                self.assertTrue((swing_ticks[ended] * dt >= 0.2 / (1 + PC.offset_rate) - dt).all(), name)
                swing_ticks = np.where(c < 0.5, swing_ticks + 1, 0)
                prev_phi, prev_c, prev_sub, prev_swing = phi, c, sub, swing_s
        np.testing.assert_allclose(state[1:9], gait("walk")[:8], atol=1e-9)  # arrived at the new gait

    def test_dynamic_character_stretches_contact_against_swing(self):
        self.assertAlmostEqual(gait("trot", 0.5)[4], 0.5)
        self.assertAlmostEqual(gait("trot", 0.0)[4], 0.5 + PC.character_stretch)  # static: longer contact
        self.assertAlmostEqual(gait("trot", 1.0)[4], 0.5 - PC.character_stretch)  # dynamic: longer swing
        self.assertEqual(gait("trot", 0.0)[8], gait("trot", 1.0)[8])  # same cycle time
        np.testing.assert_array_equal(gait("walk", 0.0)[4:8], gait("walk", 1.0)[4:8])  # walk has no d_g


class TrajectoryPlannerTest(unittest.TestCase):
    def test_global_track_is_clamped_to_estimate(self):
        p, yaw = update_track(PC, np.array([1.0, 0.0]), 0.5, np.zeros(2), 0.0, np.zeros(2), 0.0, 0.0, 0.01)
        self.assertAlmostEqual(float(np.hypot(*p)), 0.15)
        self.assertAlmostEqual(yaw, math.radians(6.0), places=4)
        p, yaw = update_track(PC, np.array([0.1, 0.0]), 0.05, np.array([1.0, 0.0]), 0.0, np.zeros(2), 0.0, 0.0, 0.01)
        np.testing.assert_allclose(p, [0.11, 0.0])  # inside the bounds: plain integration (Eq. 5.9)
        self.assertAlmostEqual(yaw, 0.05)

    def test_state_trajectory_integrates_constant_velocity_exactly(self):
        dt, v = 0.04, np.array([0.8, -0.3])
        x = state_trajectory(np.zeros(3), np.array([1.0, 2.0, 0.32]), np.zeros(3), np.zeros(3), v, 0.0, 0.0, N, dt)
        k = np.arange(1, N + 1)[:, None]
        np.testing.assert_allclose(x[:, 3:5], [1.0, 2.0] + v * k * dt, atol=1e-12)
        np.testing.assert_allclose(x[:, 9:11], np.tile(v, (N, 1)))

    def test_yaw_rate_rotates_the_velocity_along_an_arc(self):
        dt, v, w, psi0 = 0.04, 1.0, 1.5, 0.3
        x = state_trajectory(np.array([0.0, 0.0, psi0]), np.zeros(3), np.zeros(3), np.zeros(3), np.array([v, 0.0]),
                             psi0, w, N, dt)
        t = dt * np.arange(1, N + 1)
        psi = psi0 + w * t
        np.testing.assert_allclose(x[:, 2], psi)
        # Closed form of a circle of radius v / w (Eq. 5.2 with the heading turning).
        np.testing.assert_allclose(x[:, 3], v / w * (np.sin(psi) - math.sin(psi0)), atol=1e-12)
        np.testing.assert_allclose(x[:, 4], -v / w * (np.cos(psi) - math.cos(psi0)), atol=1e-12)
        np.testing.assert_allclose(x[:, 9:11], np.stack([v * np.cos(psi), v * np.sin(psi)], axis=1), atol=1e-12)
        np.testing.assert_allclose(x[:, 8], w)  # omega_z in G

    def test_planner_tick_rotates_commands_into_g_and_plans_pose(self):
        p_sh = np.zeros((4, 3))
        est = EstimatedState(standing_estimate(p_sh))
        est.yaw = math.pi / 2
        state, plan = planner_tick(PC, N, 0.32, np.zeros(PLANNER_STATE_SIZE), command("trot", drive=1.0, step=0.2),
                                   est[:], 1 / 80, 0.0)
        np.testing.assert_allclose(plan.v_drive, [0.0, 1.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(plan.v_step, [0.0, 0.2, 0.0], atol=1e-12)
        self.assertAlmostEqual(plan.x_ref[0, 5], 0.32)
        np.testing.assert_allclose(plan.x_ref[:, 4], 1.2 * plan.dt * np.arange(1, N + 1), atol=1e-12)
        self.assertTrue(np.isfinite(plan.pack()).all())
        self.assertEqual(plan.pack().size, BodyPlan.size(N))


class SwingTrajectoryTest(unittest.TestCase):
    def setUp(self):
        self.p1 = np.array([[0.0, 0.0, -0.32], [0.1, 0.0, -0.32], [-0.05, 0.02, -0.30], [0.0, 0.0, -0.32]])
        self.p2 = np.array([[0.1, 0.05, -0.32], [0.2, -0.1, -0.32], [0.05, 0.0, -0.32], [0.0, 0.0, -0.32]])
        self.h = np.full(4, 0.06)

    def at(self, phi: float):
        return f_swing(FC, np.full(4, phi), self.p1, self.p2, self.h)

    def test_endpoints_apex_and_zero_end_velocities(self):
        p, v, _ = self.at(0.0)
        np.testing.assert_allclose(p, self.p1)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        p, v, _ = self.at(1.0)
        np.testing.assert_allclose(p, self.p2)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        p, v, _ = self.at(FC.phi_apex)
        np.testing.assert_allclose(p[:, 2], np.maximum(self.p1[:, 2], self.p2[:, 2]) + 0.06)
        np.testing.assert_allclose(v[:, 2], 0.0, atol=1e-12)
        zs = np.array([self.at(phi)[0][:, 2] for phi in np.linspace(0, 1, 201)])
        np.testing.assert_allclose(zs.max(axis=0), np.maximum(self.p1[:, 2], self.p2[:, 2]) + 0.06)

    def test_derivatives_match_finite_differences(self):
        eps = 1e-6
        for phi in (0.1, 0.3, 0.5, 0.7, 0.9):
            p_m, v_m, _ = self.at(phi - eps)
            p_p, v_p, _ = self.at(phi + eps)
            _, v, a = self.at(phi)
            np.testing.assert_allclose(v, (p_p - p_m) / (2 * eps), atol=1e-6)
            np.testing.assert_allclose(a, (v_p - v_m) / (2 * eps), atol=1e-4)

    def test_xy_finishes_before_z(self):
        p, v, _ = self.at(0.5 * (FC.xy_finish + 1.0))
        np.testing.assert_allclose(p[:, :2], self.p2[:, :2])
        np.testing.assert_allclose(v[:, :2], 0.0)
        self.assertTrue((p[:, 2] > self.p2[:, 2] + 1e-4).all())  # still in the air


class FootstepPlannerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.geom = RobotModel.load("wheeled_mini_cheetah").leg_geometry
        cls.p_sh = shoulders(cls.geom)

    def test_symmetry_and_centrifugal_terms_by_hand(self):
        t_st = np.full(4, 0.2)
        p_dot, omega = np.array([0.5, 0.1, 0.0]), np.array([0.0, 0.0, 0.8])
        v_g, v_d = np.array([0.3, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])
        off = landing_offset(FC, t_st, p_dot, omega, np.zeros(3), v_g, v_d, self.p_sh, 0.3)
        x_sh, y_sh = self.p_sh[0, 0], self.p_sh[0, 1]
        v_sh = np.array([-0.8 * y_sh, 0.8 * x_sh])  # omega x p_sh
        v_hat = np.array([0.4, 0.1])  # p_dot - v_d
        hand = 0.1 * (v_hat + v_sh) + FC.k1 * (v_hat - [0.3, 0.0]) + FC.k2 * v_sh
        hand += 0.3 / (2 * 9.81) * np.array([0.1 * 0.8, -0.5 * 0.8])  # p_dot x omega
        np.testing.assert_allclose(off[0, :2], hand, atol=1e-12)
        self.assertEqual(off[0, 2], 0.0)
        big = landing_offset(FC, t_st, np.array([9.0, 0.0, 0.0]), np.zeros(3), np.zeros(3), np.zeros(3),
                             np.zeros(3), self.p_sh, 0.3)
        np.testing.assert_allclose(big[:, 0], FC.max_offset)

    def run_ticks(self, cmd: np.ndarray, seconds: float, v_body: float):
        est = EstimatedState(standing_estimate(self.p_sh))
        ps, fs = np.zeros(PLANNER_STATE_SIZE), np.zeros(footstep_state_size(N))
        assist = np.concatenate([np.full(4, FC.swing_height), np.zeros(12)])
        outs = []
        for i in range(int(seconds * 80)):
            t = i / 80
            ps, plan = planner_tick(PC, N, 0.32, ps, cmd, est[:], 1 / 80, t)
            for j in range(6):
                fs, out = footstep_tick(FC, self.p_sh, fs, plan.pack(), est[:], assist, N, t + j / 500, 1 / 500)
                outs.append((plan, FeetPlan.unpack(out, N)))
            est.x += v_body / 80
            est.vx = v_body
        return outs

    def test_contact_feet_move_with_the_driving_velocity(self):
        outs = self.run_ticks(command("stand", drive=0.8), 1.0, 0.8)
        (_, a), (_, b) = outs[-7], outs[-1]
        np.testing.assert_allclose(b.v_cmd, np.tile([0.8, 0.0, 0.0], (4, 1)), atol=1e-12)
        np.testing.assert_allclose(b.p_cmd[:, 0] - a.p_cmd[:, 0], 0.8 * 6 / 500, atol=1e-12)
        np.testing.assert_allclose(b.p_cmd[:, 2], 0.0, atol=1e-12)
        plan, fp = outs[-1]
        contact_plan = feet_command(FC, plan, 0.0, self.p_sh, np.ones(4), np.zeros(4), fp.p_cmd, fp.p_cmd,
                                    fp.p_cmd, np.zeros(4), np.zeros((4, 3)))
        np.testing.assert_allclose(contact_plan[1], np.tile(plan.v_drive, (4, 1)))

    def test_landing_from_estimate_moves_the_target_with_the_body(self):
        # A trot plan, then one tick with the body 5 cm to the left of where the plan has it: the swing
        # legs' landing targets (R frame, from the planned shoulder) move by those 5 cm with the option,
        # and not without it.
        est = standing_estimate(self.p_sh)
        ps, fs = np.zeros(PLANNER_STATE_SIZE), np.zeros(footstep_state_size(N))
        assist = np.concatenate([np.full(4, FC.swing_height), np.zeros(12)])
        cmd = command("trot")
        for i in range(12):  # 0.15 s: one diagonal is in the first half of its swing
            ps, plan = planner_tick(PC, N, 0.32, ps, cmd, est, 1 / 80, i / 80)
            fs, _ = footstep_tick(FC, self.p_sh, fs, plan.pack(), est, assist, N, i / 80, 1 / 80)
        moved = est.copy()
        moved[1] += 0.05
        t = 12 / 80
        lands = []
        for flag in (False, True):
            cfg = FootstepConfig(landing_from_estimate=flag)
            new, _ = footstep_tick(cfg, self.p_sh, fs, plan.pack(), moved, assist, N, t, 1 / 80)
            lands.append(new[_LAND].reshape(4, 3))
        swinging = plan.contact < 0.5
        self.assertTrue(swinging.any())
        np.testing.assert_allclose(lands[1][swinging, 1] - lands[0][swinging, 1], 0.05, atol=1e-9)
        np.testing.assert_allclose(lands[1][swinging, 0], lands[0][swinging, 0], atol=1e-9)

    def test_trot_feet_touch_down_on_the_ground(self):
        outs = self.run_ticks(command("trot", drive=0.5, step=0.2), 1.5, 0.7)
        z = np.array([fp.p_cmd[:, 2] for _, fp in outs])
        self.assertTrue(np.isfinite(z).all())
        self.assertGreater(z.max(), 0.05)  # swings lift by about z_apex
        self.assertLess(z.max(), FC.swing_height + 0.01)
        ends = np.diff((z > 1e-6).astype(int), axis=0) == -1  # air -> ground: touch-down ticks
        self.assertTrue(ends.any())
        self.assertTrue((np.abs(z[1:][ends]) < 2e-3).all())
        self.assertTrue((np.abs(z[:-1][ends]) < 2e-3).all())  # arrives slowly, no jump onto the ground
        p_ref = outs[-1][1].p_ref
        self.assertTrue(np.isfinite(p_ref).all())


class LeafSystemTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.robot = RobotModel.load("wheeled_mini_cheetah")

    def build(self):
        builder = DiagramBuilder()
        p_sh = shoulders(self.robot.leg_geometry)
        planner = builder.AddSystem(TrajectoryContactPlanner(PC, N, 0.32, 80.0, offset_s=0.0))
        feet = builder.AddSystem(FootstepPlanner(FC, self.robot.leg_geometry, N, 500.0, offset_s=2e-4))
        cmd = builder.AddSystem(ConstantVectorSource(command("trot", drive=0.5, step=0.1, yaw_rate=0.3)))
        est = builder.AddSystem(ConstantVectorSource(standing_estimate(p_sh)))
        builder.Connect(cmd.get_output_port(), planner.GetInputPort("modified_command"))
        builder.Connect(est.get_output_port(), planner.GetInputPort("estimated_state"))
        builder.Connect(est.get_output_port(), feet.GetInputPort("estimated_state"))
        builder.Connect(planner.GetOutputPort("body_plan"), feet.GetInputPort("body_plan"))
        builder.ExportOutput(planner.GetOutputPort("body_plan"), "body_plan")
        builder.ExportOutput(planner.GetOutputPort("contact_schedule"), "contact_schedule")
        builder.ExportOutput(feet.GetOutputPort("feet_plan"), "feet_plan")
        return builder.Build()

    def simulate(self, diagram, t: float):
        sim = Simulator(diagram)
        sim.AdvanceTo(t)
        ctx = sim.get_context()
        return [diagram.GetOutputPort(name).Eval(ctx).copy() for name in ("body_plan", "contact_schedule",
                                                                        "feet_plan")]

    def test_simulates_with_state_in_the_context(self):
        diagram = self.build()
        a = self.simulate(diagram, 0.3)
        b = self.simulate(diagram, 0.3)  # same diagram, fresh context: identical
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
            self.assertTrue(np.isfinite(x).all())
        self.assertEqual(a[0].size, BodyPlan.size(N))
        self.assertEqual(a[2].size, FeetPlan.size(N))
        plan = BodyPlan.unpack(a[0], N)
        self.assertGreater(plan.t_plan, 0.2)
        self.assertEqual(set(np.unique(a[1][:4])) <= {0.0, 1.0}, True)
        self.assertGreater(plan.x_ref[-1, 3], plan.x_ref[0, 3])  # moving forward
