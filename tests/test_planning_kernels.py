"""The planning blocks' compiled kernels (issue 10) against their numpy originals, which the other
planner tests check against the thesis: same numbers to rounding, over closed sequences of ticks
(each implementation carrying its own state, so a difference would grow) and random inputs."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.config.controller_config import InputModifierConfig
from hybrid_drake.config.locomotion_config import AssistantConfig, PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES, MODIFIED_COMMAND_SIZE, USER_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import EstimatedState, initial_estimate
from hybrid_drake.model.kinematics import inverse_kinematics
from hybrid_drake.model.plan_ports import BodyPlan
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.assistant_kernels import assistant_tick_k, pack_assistant_config
from hybrid_drake.planning.contact_planner import (
    advance_gait,
    contact_trajectory,
    gait_target,
    initial_gait_state,
    leg_phases,
    schedule_phase,
)
from hybrid_drake.planning.driving_assistant import assistant_tick
from hybrid_drake.planning.footstep_kernels import (
    pack_leg_geometry,
)
from hybrid_drake.planning.footstep_planner import shoulders
from hybrid_drake.planning.gait_kernels import (
    advance_gait_k,
    contact_trajectory_k,
    gait_target_k,
    leg_phases_k,
    pack_gait_config,
    pack_gaits,
)
from hybrid_drake.planning.input_modifier import modify, modify_k, pack_modifier_config
from hybrid_drake.planning.trajectory_contact_system import PLANNER_STATE_SIZE, planner_tick
from hybrid_drake.planning.trajectory_kernels import (
    contact_schedule_k,
    driving_plan_k,
    pack_track_config,
    state_trajectory_k,
)
from hybrid_drake.planning.trajectory_planner import (
    compensation,
    state_command,
    state_trajectory,
    update_compensation,
    update_track,
    yaw_to_global,
)

N, ATOL = 10, 1e-11
PC = PlannerConfig()


def _command(gait: str, drive: float, step: float, yaw_rate: float, character: float = 0.5) -> np.ndarray:
    c = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    c.gait, c.gait_character = GAIT_NAMES.index(gait), character
    c.v_drive_x, c.v_step_x, c.v_yaw = drive, step, yaw_rate
    return c[:]


class GaitAndTrajectoryKernelTest(unittest.TestCase):
    def test_gait_kernels_match_contact_planner(self):
        rng = np.random.default_rng(3)
        cfg = PlannerConfig(character_stretch=0.2)
        gc, gaits = pack_gait_config(cfg), pack_gaits()
        for index in [*range(len(GAIT_NAMES)), -1.0, len(GAIT_NAMES), 2.4, np.nan, np.inf]:
            for character in (0.0, 0.3, 0.5, 1.0, np.nan):
                np.testing.assert_array_equal(gait_target_k(gc, gaits, float(index), character),
                                              gait_target(cfg, index, character))
        for _ in range(300):
            a, b = rng.choice(GAIT_NAMES, 2)
            target = gait_target(cfg, GAIT_NAMES.index(b), rng.uniform())
            state = initial_gait_state(gait_target(cfg, GAIT_NAMES.index(a), rng.uniform()))
            state[0] = rng.uniform()
            for _ in range(int(rng.integers(1, 40))):
                dt = rng.uniform(0.002, 0.05)
                nxt = advance_gait(cfg, state, target, dt)
                np.testing.assert_allclose(advance_gait_k(gc, state, target, dt), nxt, atol=1e-15, rtol=0.0)
                state = nxt
            for got, want in zip(leg_phases_k(state), leg_phases(state), strict=True):
                np.testing.assert_allclose(got, want, atol=1e-15, rtol=0.0)
            s_ref, dt = contact_trajectory_k(gc, state, target, N)
            want, want_dt = contact_trajectory(cfg, state, target, N)
            np.testing.assert_array_equal(s_ref, want)
            self.assertEqual(dt, want_dt)

    def test_state_trajectory_kernel(self):
        rng = np.random.default_rng(4)
        for yaw_rate in (0.0, 1e-12, 0.7, -1.3):
            args = (rng.normal(0, 0.3, 3), rng.normal(0, 1, 3), rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 3),
                    rng.normal(0, 1, 2), float(rng.uniform(-3, 3)), yaw_rate, 12, 0.035)
            np.testing.assert_allclose(state_trajectory_k(*args), state_trajectory(*args), atol=1e-13, rtol=0.0)


    def test_driving_plan_kernel_matches_the_numpy_planner(self):
        """driving_plan_k against planner_tick's driving-stepping tail written with trajectory_planner.py's
        and contact_planner.py's numpy functions (as planner_tick was before the kernels)."""
        rng = np.random.default_rng(8)
        cfg = PlannerConfig(track_distance=0.05, track_angle=0.05, comp_gain=3.0)
        gc, pk = pack_gait_config(cfg), pack_track_config(cfg)
        for i in range(300):
            target = gait_target(cfg, GAIT_NAMES.index(rng.choice(GAIT_NAMES)), rng.uniform())
            state = np.zeros(PLANNER_STATE_SIZE)
            state[0] = float(i % 10 != 0)
            state[1:7] = rng.normal(0.0, 0.1, 6)
            state[7:17] = advance_gait(cfg, initial_gait_state(target), target, rng.uniform(0.0, 0.4))
            new = state.copy()
            new[1:7] += rng.normal(0.0, 0.01, 6)
            c = ModifiedCommand(rng.normal(0.0, 0.5, MODIFIED_COMMAND_SIZE))
            est = rng.normal(0.0, 0.3, 31)
            low, low_rate = -rng.uniform(0.0, 0.05), rng.normal()
            settling, n = bool(i % 3 == 0), int(rng.integers(4, 16))
            got_state, got = driving_plan_k(pk, gc, state, new, c[:], est, target, 0.3, low, low_rate, n, 0.0125,
                                            0.5, settling, 0.0)
            want_state, want = _reference_driving_plan(cfg, state, new, c, est, target, 0.3, low, low_rate, n,
                                                       0.0125, 0.5, settling)
            np.testing.assert_allclose(got_state, want_state, atol=1e-13, rtol=0.0)
            np.testing.assert_allclose(got, want.pack(), atol=1e-13, rtol=0.0)
            np.testing.assert_array_equal(contact_schedule_k(got, n), np.concatenate(
                [want.contact, schedule_phase(want.contact, want.phase, want.swing_s)]))


def _reference_driving_plan(cfg, state, new, c, est, target, height, low, low_rate, n, dt_tick, t, settling):
    new = new.copy()
    heading = float(new[3])
    rpy_off = np.array([c.roll_off, c.pitch_off, c.yaw_off])
    v_step_y, v_drive_y = np.array([c.v_step_x, c.v_step_y]), np.array([c.v_drive_x, c.v_drive_y])
    if state[0] >= 0.5:
        v_g = yaw_to_global(v_step_y, heading) + yaw_to_global(v_drive_y, heading)
        new[1:3], new[3] = update_track(cfg, state[1:3], heading, v_g[:2], c.v_yaw, est[0:2], est[12], c.yaw_off,
                                        dt_tick)
        heading = float(new[3])
        new[4:6] = update_compensation(cfg, state[4:6], rpy_off[:2], est[10:12], dt_tick)
    contact, sub, stance_s, swing_s = leg_phases(new[7:17])
    if contact.any() and state[0] >= 0.5 and (not settling or abs(est[5]) < 0.3):
        new[6] = np.mean(est[19:31].reshape(4, 3)[contact > 0.5, 2])
    s_ref, dt = contact_trajectory(cfg, new[7:17], target, n)
    v_step, v_drive = yaw_to_global(v_step_y, heading), yaw_to_global(v_drive_y, heading)
    a_step = yaw_to_global(np.array([c.a_step_x, c.a_step_y]), heading)
    a_drive = yaw_to_global(np.array([c.a_drive_x, c.a_drive_y]), heading)
    theta_pose = rpy_off + np.array([0.0, 0.0, heading])
    p_pose = np.array([*new[1:3], new[6] + height + c.height_off + low])
    p_dot_pose = np.array([0.0, 0.0, c.height_rate + low_rate])
    rpy_rate = np.array([c.roll_rate, c.pitch_rate, c.yaw_off_rate])
    x_ref = state_trajectory(theta_pose + compensation(cfg, new[4:6], v_step + v_drive), p_pose, rpy_rate, p_dot_pose,
                             v_step_y + v_drive_y, heading, c.v_yaw, n, dt)
    theta_dot, p_dot = rpy_rate + np.array([0.0, 0.0, c.v_yaw]), p_dot_pose + v_step + v_drive
    x_cmd = state_command(theta_pose, p_pose, theta_dot, p_dot, c.a_yaw, a_step + a_drive, dt)
    return new, BodyPlan(x_ref, s_ref, dt, x_cmd, v_drive, a_drive, v_step, a_step, contact, sub, stance_s, swing_s,
                         0.0, t)


class AssistantAndModifierKernelTest(unittest.TestCase):
    def test_assistant_kernel_matches_assistant_tick(self):
        robot = RobotModel.load("wheeled_mini_cheetah")
        geom = robot.leg_geometry
        p_sh = np.ascontiguousarray(shoulders(geom))
        rng = np.random.default_rng(5)
        for cfg in (AssistantConfig(), AssistantConfig(period_rule="printed", turn_feedforward=False, k_p=0.7)):
            k_args = (pack_assistant_config(cfg), pack_gait_config(PC), pack_gaits(), pack_leg_geometry(geom),
                      geom.r, geom.b_end, p_sh)
            est = EstimatedState(initial_estimate())
            est.z = 0.3
            ps = np.zeros(PLANNER_STATE_SIZE)
            ref, ker = np.zeros(33), np.zeros(33)
            stand = p_sh.copy()
            stand[:, 2] = -0.3
            q0 = inverse_kinematics(geom, stand - geom.hip_offsets)[0].ravel()
            for i in range(160):
                step = 0.3 if 60 <= i < 80 else 0.0  # the plain gait while stepping
                cmd = _command("trot" if i % 50 < 40 else "walk", 0.8, step, 0.5 * np.sin(i / 20), rng.uniform())
                ps, plan = planner_tick(PC, N, 0.3, ps, cmd, est[:], 1 / 80, i / 80)
                est[10:13], est[0:2] = rng.normal(0.0, 0.05, 3), est[0:2] + [0.01, 0.0]
                q = q0 + rng.normal(0.0, 0.05, 12)
                vec = plan.pack()
                ref, *out_ref = assistant_tick(cfg, PC, geom, ref, est[:], q, vec, cmd, N, 1 / 80, 0.06)
                ker, *out_ker = assistant_tick_k(*k_args, ker, est[:], q, vec, cmd, N, 1 / 80, 0.06)
                np.testing.assert_allclose(ker, ref, atol=ATOL, rtol=0.0)
                for got, want in zip(out_ker, out_ref, strict=True):
                    np.testing.assert_allclose(got, want, atol=ATOL, rtol=0.0)
            self.assertLess(ref[25:29].min(), 0.99)  # some utility fell: the error paths ran

    def test_modifier_kernel_matches_modify(self):
        rng = np.random.default_rng(6)
        cfg = InputModifierConfig()
        mc = pack_modifier_config(cfg)
        ref = ker = np.zeros(MODIFIED_COMMAND_SIZE)
        for i in range(2000):
            if i % 37 == 0:  # steps, reversals and values beyond every limit
                user = rng.uniform(-5.0, 5.0, USER_COMMAND_SIZE)
            ref, ker = modify(cfg, ref, user, 1 / 80), modify_k(mc, ker, user, 1 / 80)
            np.testing.assert_allclose(ker, ref, atol=1e-14, rtol=0.0)


if __name__ == "__main__":
    unittest.main()
