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
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.contact_planner import (
    GaitRow,
    advance_gait,
    contact_trajectory,
    gait_target,
    initial_gait_state,
    leg_phases,
    pack_gait_config,
    pack_gaits,
)
from hybrid_drake.planning.footstep_kernels import shoulders
from hybrid_drake.planning.footstep_system import FootstepPlanner
from hybrid_drake.planning.trajectory_contact_system import (
    PLANNER_STATE_SIZE,
    TrajectoryContactPlanner,
    planner_tick,
)
from hybrid_drake.planning.trajectory_planner import (
    PlannerState,
    contact_schedule,
    driving_plan,
    pack_track_config,
    state_trajectory,
)

PC, FC, N = PlannerConfig(), FootstepConfig(), 10
GC, GAITS = pack_gait_config(PC), pack_gaits()


def gait(name: str, character: float = 0.5) -> np.ndarray:
    return gait_target(GC, GAITS, float(GAIT_NAMES.index(name)), character)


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
        s_ref, dt = contact_trajectory(GC, initial_gait_state(target), target, N)
        self.assertAlmostEqual(N * dt, target[8])
        np.testing.assert_array_equal(s_ref[:, 0], s_ref[:, 3])  # FR with HL
        np.testing.assert_array_equal(s_ref[:, 1], s_ref[:, 2])  # FL with HR
        np.testing.assert_array_equal(s_ref[:, 0], 1.0 - s_ref[:, 1])  # pairs alternate
        self.assertEqual(s_ref[:, 0].sum(), N / 2)

    def test_stand_is_all_contact(self):
        target = gait("stand")
        s_ref, _ = contact_trajectory(GC, initial_gait_state(target), target, N)
        self.assertTrue((s_ref == 1.0).all())
        contact, _, _, swing_s = leg_phases(initial_gait_state(target))
        np.testing.assert_array_equal(contact, 1.0)
        np.testing.assert_array_equal(swing_s, 0.0)

    def test_gait_table_is_the_published_one(self):
        """Gait.cpp's offsets and durations in tenths of a cycle (reference/mini_cheetah.md), walk with the
        thesis's three legs in contact (stance 0.75), outside the table stand (pure driving)."""
        published = {"trot": ((0, 5, 5, 0), (5, 5, 5, 5)), "bound": ((5, 5, 0, 0), (4, 4, 4, 4)),
                     "pronk": ((0, 0, 0, 0), (4, 4, 4, 4)), "pace": ((5, 0, 5, 0), (5, 5, 5, 5)),
                     "gallop": ((0, 2, 7, 9), (4, 4, 4, 4))}
        for name, (offsets, stance) in published.items():
            row = GAITS[GAIT_NAMES.index(name)]
            np.testing.assert_allclose(row[GaitRow.offset:GaitRow.offset + 4], np.array(offsets) / 10, err_msg=name)
            np.testing.assert_allclose(row[GaitRow.stance:GaitRow.stance + 4], np.array(stance) / 10, err_msg=name)
            np.testing.assert_array_equal(gait(name), row[:GaitRow.dynamic])  # d_g = 0: the table as it is
        np.testing.assert_allclose(gait("walk")[:8], [0.0, 0.3, 0.5, 0.8, 0.75, 0.75, 0.75, 0.75])
        for index in (-1.0, len(GAIT_NAMES), np.nan, np.inf, -np.inf):
            np.testing.assert_array_equal(gait_target(GC, GAITS, index, 0.5), gait("stand"), err_msg=str(index))
        np.testing.assert_array_equal(gait_target(GC, GAITS, 1.4, np.nan), gait("trot"))  # rounded; NaN: d_g = 0

    def test_gait_change_mid_cycle_keeps_every_leg_phase_continuous(self):
        dt = 1.0 / 80.0
        state = initial_gait_state(gait("trot"))
        for _ in range(7):  # mid-cycle
            state = advance_gait(GC, state, gait("trot"), dt)
        prev_phi = (state[0] - state[1:5]) % 1.0
        prev_c, prev_sub, _, prev_swing = leg_phases(state)
        swing_ticks = np.where(prev_c < 0.5, np.inf, 0.0)  # swings under way at the start: length unknown
        for name, ticks in (("pace", 80), ("bound", 80), ("stand", 120), ("walk", 160)):
            for _ in range(ticks):
                state = advance_gait(GC, state, gait(name), dt)
                phi = (state[0] - state[1:5]) % 1.0
                step = (phi - prev_phi) % 1.0
                # Forward, and never faster than (1 + offset_rate) cycles per cycle: no jump.
                self.assertTrue((step > 0.0).all() and (step <= (1 + PC.offset_rate) * dt / 0.4 + 1e-9).all())
                c, sub, _, swing_s = leg_phases(state)
                # Inside a sub-phase the progress only grows; a switch starts the next one from ~0.
                # (Legs standing, now or a tick ago, have no sub-phase to keep: contact_schedule says -1.)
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
        self.assertAlmostEqual(gait("pronk", 2.0)[4], 0.4 - PC.character_stretch)  # d_g bounded to [-1, 1]
        tight = PlannerConfig(character_stretch=0.5)
        stretched = gait_target(pack_gait_config(tight), GAITS, float(GAIT_NAMES.index("trot")), 0.0)
        self.assertEqual(stretched[4], tight.stance_max)  # and the fraction to [stance_min, stance_max]


class TrajectoryPlannerTest(unittest.TestCase):
    def plan(self, state: np.ndarray, cmd: np.ndarray, est: np.ndarray, n: int = N) -> tuple[np.ndarray, BodyPlan]:
        """driving_plan with the gait already advanced (new = state), trot, at the default height."""
        new, packed = driving_plan(pack_track_config(PC), GC, state, state.copy(), cmd, est, gait("trot"), 0.32, 0.0,
                                   0.0, n, 1 / 80, 0.0, False, 0.0)
        return new, BodyPlan.unpack(packed, n)

    def started(self, track: tuple[float, float], heading: float) -> np.ndarray:
        state = np.zeros(PLANNER_STATE_SIZE)
        state[PlannerState.started], state[PlannerState.heading] = 1.0, heading
        state[PlannerState.track:PlannerState.track + 2] = track
        state[PlannerState.gait:PlannerState.gait + 10] = initial_gait_state(gait("trot"))
        return state

    def test_global_track_is_clamped_to_estimate(self):
        """Eq. 5.9: within p^dist = 15 cm and theta^dist = 6 degrees of the estimate, else plain integration."""
        T = PlannerState
        est = initial_estimate()
        new, _ = self.plan(self.started((1.0, 0.0), 0.5), command("trot"), est)
        self.assertAlmostEqual(float(np.hypot(*new[T.track:T.track + 2])), 0.15)
        self.assertAlmostEqual(new[T.heading], math.radians(6.0), places=4)
        new, _ = self.plan(self.started((0.1, 0.0), 0.05), command("trot", drive=1.0), est)
        # inside the bounds: v_d rotated by the heading (Eq. 5.2), integrated over the tick
        np.testing.assert_allclose(new[T.track:T.track + 2], [0.1 + math.cos(0.05) / 80, math.sin(0.05) / 80])
        self.assertAlmostEqual(new[T.heading], 0.05)

    def test_mirror_symmetry(self):
        """Mirrored in G's xz plane (y, lateral velocities, yaw, yaw rate, roll and the roll integral negated),
        the plan is the mirror image; the contact schedule, a function of the gait clock alone, is unchanged."""
        T = PlannerState
        state = self.started((0.05, 0.02), 0.1)
        state[T.integral:T.integral + 2] = 0.03, -0.02
        cmd = ModifiedCommand(command("trot", 0.8, 0.2, 0.6))
        cmd.v_drive_y, cmd.roll_off, cmd.roll_rate, cmd.height_off, cmd.a_drive_x = 0.1, 0.05, 0.2, -0.02, 0.5
        cmd.a_drive_y, cmd.a_yaw, cmd.yaw_off = 0.3, -0.4, 0.05
        est = EstimatedState(standing_estimate(np.tile([0.2, 0.1, 0.0], (4, 1))))
        est.x, est.y, est.yaw, est.roll, est.pitch = 0.03, 0.01, 0.08, 0.02, -0.01
        m_state, m_cmd, m_est = state.copy(), ModifiedCommand(cmd[:].copy()), EstimatedState(est[:].copy())
        m_state[[T.track + 1, T.heading, T.integral]] *= -1.0
        for name in ("v_drive_y", "v_step_y", "a_drive_y", "a_step_y", "v_yaw", "a_yaw", "roll_off", "yaw_off",
                     "roll_rate", "yaw_off_rate"):
            setattr(m_cmd, name, -getattr(m_cmd, name))
        for name in ("y", "vy", "roll", "yaw"):
            setattr(m_est, name, -getattr(m_est, name))
        a, plan = self.plan(state, cmd[:], est[:])
        b, mirror = self.plan(m_state, m_cmd[:], m_est[:])
        flip = np.array([-1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1.0])  # (roll, pitch, yaw, x, y, z, omega, v)
        np.testing.assert_allclose(mirror.x_ref, plan.x_ref * flip, atol=1e-12)
        np.testing.assert_allclose(mirror.x_cmd, plan.x_cmd * np.r_[flip[:6], flip[:6], flip[:6]], atol=1e-12)
        for got, want in ((mirror.v_drive, plan.v_drive), (mirror.a_step, plan.a_step)):
            np.testing.assert_allclose(got, want * [1, -1, 1], atol=1e-12)
        np.testing.assert_array_equal(mirror.s_ref, plan.s_ref)
        np.testing.assert_allclose(b[[T.track + 1, T.heading, T.integral]], -a[[T.track + 1, T.heading, T.integral]],
                                   atol=1e-12)
        self.assertGreater(abs(a[T.integral]), 0.0)
        self.assertGreater(np.ptp(plan.x_ref[:, 4]), 0.01)  # the mirrored quantities are not all zero

    def test_contact_schedule_is_the_phase_or_minus_one_for_stand(self):
        _, plan = self.plan(self.started((0.0, 0.0), 0.0), command("trot"), initial_estimate())
        schedule = contact_schedule(plan.pack(), N)
        np.testing.assert_array_equal(schedule, np.concatenate([plan.contact, plan.phase]))
        stand = self.started((0.0, 0.0), 0.0)
        stand[PlannerState.gait:PlannerState.gait + 10] = initial_gait_state(gait("stand"))
        _, plan = self.plan(stand, command("stand"), initial_estimate())
        np.testing.assert_array_equal(contact_schedule(plan.pack(), N), [1, 1, 1, 1, -1, -1, -1, -1])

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

    def test_omega_is_the_rate_of_the_rotation(self):
        """X_ref's omega (in G) against a central difference of R(theta(t)) = Rz Ry Rx (Eq. 4.1), omega^ =
        R_dot R^T: Eq. 4.2's R' with the exact -sin(pitch) entry, at a pitch far from level."""
        dt, theta0, rates = 0.04, np.array([0.2, 0.5, -0.3]), np.array([0.4, -0.7, 0.0])
        x = state_trajectory(theta0, np.zeros(3), rates, np.zeros(3), np.zeros(2), 0.0, 0.9, N, dt)
        theta_dot, h = rates + [0.0, 0.0, 0.9], 1e-6
        for k in range(N):
            r_dot = (rotation_rpy(x[k, 0:3] + theta_dot * h) - rotation_rpy(x[k, 0:3] - theta_dot * h)) / (2 * h)
            w = r_dot @ rotation_rpy(x[k, 0:3]).T
            np.testing.assert_allclose(w + w.T, 0.0, atol=1e-8)
            np.testing.assert_allclose(x[k, 6:9], [w[2, 1], w[0, 2], w[1, 0]], atol=1e-8)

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
