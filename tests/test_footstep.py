"""Footstep planner (thesis 5.2): the kernels of planning/footstep_kernels.py that the FootstepPlanner
runs, against references that do not reuse them: pinocchio's kinematics of the URDF for the measured
touch-down points, finite differences and the boundary values of Figure 5.6 for the swing, the
closed forms and the mirror symmetry of Eq. 5.23-5.27 for the landing offsets, the feet command
against P_ref (Eq. 5.31), and a frozen record of today's ticks as a regression anchor."""

from __future__ import annotations

import unittest
from pathlib import Path

import numpy as np
import pinocchio as pin
from test_kinematics import pin_wheel_frames, random_leg_angles, torus_lowest_point

from hybrid_drake.config.locomotion_config import FootstepConfig, PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES, MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import (
    ANGULAR_VELOCITY_G,
    CONTACT_POINTS,
    POSITION,
    RPY,
    VELOCITY,
    EstimatedState,
    initial_estimate,
)
from hybrid_drake.model.plan_ports import (
    A_V_ASSIST,
    A_Z_APEX,
    ASSISTANT_SIZE,
    X_P,
    FeetPlan,
)
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.footstep_kernels import (
    S_CONTACT,
    S_LAND,
    S_P_REF,
    footstep_state_size,
    footstep_tick,
    footstep_update,
    pack_leg_geometry,
    shoulders,
    touchdown_points,
)
from hybrid_drake.planning.swing_kernels import (
    landing_offsets,
    pack_footstep_config,
    swing_leg,
)
from hybrid_drake.planning.trajectory_contact_system import PLANNER_STATE_SIZE, planner_tick

N, PC, FC = 10, PlannerConfig(), FootstepConfig()
ROBOT = RobotModel.load("wheeled_mini_cheetah")
GEOM = ROBOT.leg_geometry
P_SH = np.ascontiguousarray(shoulders(GEOM))
MIRROR = np.diag([1.0, -1.0, 1.0])  # the body's left-right reflection; legs FR<->FL, HR<->HL
MIRROR_LEGS = [1, 0, 3, 2]
NO_FEET, NO_TARGET = np.zeros((4, 3)), np.zeros(3)


def command(gait: str, drive: float = 0.0, step: float = 0.0, yaw_rate: float = 0.0) -> np.ndarray:
    c = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    c.gait, c.gait_character = GAIT_NAMES.index(gait), 0.5
    c.v_drive_x, c.v_step_x, c.v_yaw = drive, step, yaw_rate
    return c[:]


def assistant(z_apex: float = FC.swing_height) -> np.ndarray:
    a = np.zeros(ASSISTANT_SIZE)
    a[A_Z_APEX:A_Z_APEX + 4] = z_apex
    return a


def standing_estimate(height: float = 0.32) -> np.ndarray:
    est = EstimatedState(initial_estimate())
    est.z = height
    cps = P_SH.copy()
    cps[:, 2] = 0.0
    est[CONTACT_POINTS] = cps.ravel()
    return est[:]


def swing(cfg: FootstepConfig, phi: float, p1: np.ndarray, p2: np.ndarray, z_apex: float = 0.06,
          jump_to: np.ndarray | None = None) -> np.ndarray:
    """(3, 3): f_swing, f', f'' of one leg; jump_to: the jump's p_planner (driving-jumping)."""
    out = np.empty((3, 3))
    target = np.zeros(3) if jump_to is None else np.asarray(jump_to, dtype=float)
    swing_leg(pack_footstep_config(cfg), phi, p1, p2, z_apex, jump_to is not None, target, out[0], out[1], out[2])
    return out


def offsets(cfg: FootstepConfig, p_dot, omega, v_step, v_drive, rpy=(0.0, 0.0, 0.0), height: float = 0.3,
            t_stance: float = 0.2) -> np.ndarray:
    rsh = np.ascontiguousarray(P_SH @ rotation_rpy(np.array(rpy, dtype=float)).T)
    return landing_offsets(pack_footstep_config(cfg), np.full(4, t_stance), np.array(p_dot, dtype=float),
                           np.array(omega, dtype=float), rsh, np.array(v_step, dtype=float),
                           np.array(v_drive, dtype=float), height)


class SwingTrajectoryTest(unittest.TestCase):
    """f_swing of 5.2.3 (Figure 5.6) on legs that start and end at different heights."""

    P1 = np.array([[0.0, 0.0, -0.32], [0.1, 0.0, -0.32], [-0.05, 0.02, -0.30], [0.0, 0.0, -0.32]])
    P2 = np.array([[0.1, 0.05, -0.32], [0.2, -0.1, -0.32], [0.05, 0.0, -0.32], [0.0, 0.0, -0.35]])
    OTHER = FootstepConfig(landing_offset=[0.01, -0.02, 0.03], lift_shape=-1.0, land_shape=2.5, xy_finish=0.6)

    def test_endpoints_apex_and_zero_end_velocities(self):
        for p1, p2 in zip(self.P1, self.P2, strict=True):
            top = max(p1[2], p2[2]) + 0.06
            np.testing.assert_allclose(swing(FC, 0.0, p1, p2)[:2], [p1, np.zeros(3)], atol=1e-15)
            np.testing.assert_allclose(swing(FC, 1.0, p1, p2)[:2], [p2, np.zeros(3)], atol=1e-15)
            f = swing(FC, FC.phi_apex, p1, p2)
            self.assertAlmostEqual(f[0, 2], top, places=15)
            self.assertAlmostEqual(f[1, 2], 0.0, places=15)
            z = [swing(FC, phi, p1, p2)[0, 2] for phi in np.linspace(0.0, 1.0, 401)]
            self.assertAlmostEqual(max(z), top, places=15)  # the apex is the highest point
            # Outside [0, 1] the phase is clamped.
            np.testing.assert_array_equal(swing(FC, -0.2, p1, p2), swing(FC, 0.0, p1, p2))
            np.testing.assert_array_equal(swing(FC, 1.3, p1, p2), swing(FC, 1.0, p1, p2))

    def test_derivatives_match_finite_differences(self):
        eps = 1e-6
        for cfg in (FC, self.OTHER):
            for jump_to in (None, np.array([0.02, -0.01, 0.12])):
                for phi in (0.05, 0.2, 0.3, 0.5, 0.7, 0.75, 0.9, 0.97):  # away from phi_apex and xy_finish
                    for p1, p2 in zip(self.P1, self.P2, strict=True):
                        lo, mid, hi = (swing(cfg, phi + d, p1, p2, 0.08, jump_to) for d in (-eps, 0.0, eps))
                        np.testing.assert_allclose(mid[1], (hi[0] - lo[0]) / (2 * eps), atol=1e-7)
                        np.testing.assert_allclose(mid[2], (hi[1] - lo[1]) / (2 * eps), atol=2e-5)

    def test_z_rises_then_falls_for_every_shape(self):
        # u' = s (1 - s) (6 + 2c - 4 c s) >= 0 for c in [-3, 3]: no dip below the lift-off height, no
        # overshoot of the apex, for any configured shape.
        phis = np.linspace(0.0, 1.0, 201)
        for c in (-3.0, -1.0, 0.0, 2.0, 3.0):
            cfg = FootstepConfig(lift_shape=c, land_shape=c)
            for p1, p2 in zip(self.P1, self.P2, strict=True):
                vz = np.array([swing(cfg, phi, p1, p2)[1, 2] for phi in phis])
                rising = phis < cfg.phi_apex
                self.assertTrue((vz[rising] >= -1e-12).all() and (vz[~rising] <= 1e-12).all(), c)

    def test_lift_off_fast_touch_down_soft(self):
        # u''(0) = 2 (3 + c), u''(1) = 2c - 6 in s; with s = phi / phi_apex on the way up and
        # (phi - phi_apex) / (1 - phi_apex) on the way down.
        p1, p2, h = np.array([0.0, 0.0, -0.3]), np.array([0.1, 0.0, -0.3]), 0.06
        pa, c_up, c_down = FC.phi_apex, FC.lift_shape, FC.land_shape
        self.assertAlmostEqual(swing(FC, 0.0, p1, p2, h)[2, 2], h * 2 * (3 + c_up) / pa**2, places=9)
        self.assertAlmostEqual(swing(FC, 1.0, p1, p2, h)[2, 2], -h * (2 * c_down - 6) / (1 - pa) ** 2, places=9)

    def test_xy_finishes_before_z(self):
        # Swing-leg retraction: xy has arrived (and stopped) at xy_finish, z is still in the air.
        for p1, p2 in zip(self.P1, self.P2, strict=True):
            f = swing(FC, 0.5 * (FC.xy_finish + 1.0), p1, p2)
            np.testing.assert_allclose(f[0, :2], p2[:2], atol=1e-15)
            np.testing.assert_array_equal(f[1:, :2], 0.0)
            self.assertGreater(f[0, 2], p2[2] + 1e-3)

    def test_p_planner_moves_the_target(self):
        # Eq. 5.34: p_target = p2 + p_planner (the config's landing_offset while stepping).
        for p1, p2 in zip(self.P1, self.P2, strict=True):
            np.testing.assert_allclose(swing(self.OTHER, 1.0, p1, p2)[0], p2 + self.OTHER.landing_offset, atol=1e-15)

    def test_jump_flight_is_one_cubic_to_the_tuck(self):
        p1, p2, tuck = np.array([0.0, 0.0, -0.3]), np.array([0.05, 0.0, -0.3]), np.array([0.0, 0.0, 0.06])
        np.testing.assert_allclose(swing(FC, 0.0, p1, p2, jump_to=tuck)[:2], [p1, np.zeros(3)], atol=1e-15)
        np.testing.assert_allclose(swing(FC, 1.0, p1, p2, jump_to=tuck)[:2], [p2 + tuck, np.zeros(3)], atol=1e-15)
        for phi in (0.25, 0.5, 0.75):  # z: 3 phi^2 - 2 phi^3 of the whole way
            self.assertAlmostEqual(swing(FC, phi, p1, p2, jump_to=tuck)[0, 2],
                                   p1[2] + 0.06 * (3 * phi**2 - 2 * phi**3), places=15)


class LandingOffsetTest(unittest.TestCase):
    """Eq. 5.23-5.27."""

    def test_raibert_step_at_the_commanded_speed(self):
        # No turn, the body at the commanded v_g + v_d: p_off = t_stance / 2 v_hat (the Raibert
        # heuristic's neutral point), the same under every shoulder.
        off = offsets(FC, [0.7, 0.1, 0.0], [0.0, 0.0, 0.0], [0.3, 0.1, 0.0], [0.4, 0.0, 0.0], t_stance=0.25)
        np.testing.assert_allclose(off, np.tile([0.125 * 0.3, 0.125 * 0.1, 0.0], (4, 1)), atol=1e-15)

    def test_feedback_and_shoulder_terms_by_hand(self):
        # p_dot = (0.5, 0.1, 0), omega = (0, 0, 0.8), v_g = (0.3, 0, 0), v_d = (0.1, 0, 0), level body:
        # v_hat = (0.4, 0.1), v_sh = 0.8 (-y_sh, x_sh), p_dot x omega = (0.08, -0.4, 0).
        off = offsets(FC, [0.5, 0.1, 0.0], [0.0, 0.0, 0.8], [0.3, 0.0, 0.0], [0.1, 0.0, 0.0], height=0.3)
        for leg in range(4):
            x_sh, y_sh = P_SH[leg, 0], P_SH[leg, 1]
            v_sh = np.array([-0.8 * y_sh, 0.8 * x_sh])
            want = 0.1 * (np.array([0.4, 0.1]) + v_sh) + FC.k1 * np.array([0.1, 0.1]) + FC.k2 * v_sh
            want += 0.3 / (2 * 9.81) * np.array([0.08, -0.4])
            np.testing.assert_allclose(off[leg, :2], want, atol=1e-15)
        np.testing.assert_array_equal(off[:, 2], 0.0)

    def test_mirror_symmetry(self):
        # The body's left-right reflection M maps velocities v -> M v and the angular velocity (an axial
        # vector) omega -> -M omega; the right legs' offsets then are the left legs' mirrored.
        rng = np.random.default_rng(3)
        for _ in range(50):
            p_dot, omega, v_g, v_d = rng.normal(0.0, 0.5, (4, 3))
            rpy = rng.normal(0.0, 0.2, 3)
            off = offsets(FC, p_dot, omega, v_g, v_d, rpy)
            mirrored = offsets(FC, MIRROR @ p_dot, -MIRROR @ omega, MIRROR @ v_g, MIRROR @ v_d,
                               [-rpy[0], rpy[1], -rpy[2]])
            np.testing.assert_allclose(mirrored[MIRROR_LEGS], off @ MIRROR, atol=1e-15)

    def test_clamped_to_the_leg_reach(self):
        off = offsets(FC, [9.0, -9.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        np.testing.assert_array_equal(off[:, :2], np.tile([FC.max_offset, -FC.max_offset], (4, 1)))


class TouchdownPointsTest(unittest.TestCase):
    def test_matches_pinocchio_torus_placed_by_the_estimated_pose(self):
        # Eq. 4.4 and Eq. 4.1 against the lowest point of pinocchio's tire torus, with the body at an
        # estimated pose: p + R(rpy) p_B.
        rng = np.random.default_rng(1)
        legs = pack_leg_geometry(GEOM)
        for q in random_leg_angles(rng, 50):
            est = initial_estimate()
            est[POSITION], est[RPY] = rng.uniform(-1, 1, 3), rng.uniform(-0.5, 0.5, 3)
            centres, axes, _ = pin_wheel_frames(q)
            p_b = np.array([torus_lowest_point(centres[i], axes[i], GEOM.r, GEOM.b_end) for i in range(4)])
            want = est[POSITION] + p_b @ pin.rpy.rpyToMatrix(*est[RPY]).T
            np.testing.assert_allclose(touchdown_points(legs, GEOM.r, GEOM.b_end, est, q.ravel()), want, atol=1e-9)


def tick(state: np.ndarray, plan_vec: np.ndarray, est: np.ndarray, t: float, dt: float,
         cfg: FootstepConfig = FC, assist: np.ndarray | None = None) -> tuple[np.ndarray, FeetPlan]:
    """footstep_tick without measured feet (the estimate's contact points), stepping."""
    new, out = footstep_tick(pack_footstep_config(cfg), P_SH, state, plan_vec, est,
                             assistant() if assist is None else assist, N, t, dt, NO_FEET, False, NO_TARGET)
    return new, FeetPlan.unpack(out, N)


class FootstepTickTest(unittest.TestCase):
    """footstep_tick on plans of the trajectory and contact planner (planner_tick), at 80 and 500 Hz."""

    def run_ticks(self, cmd: np.ndarray, seconds: float, v_body: float):
        est = EstimatedState(standing_estimate())
        ps, fs = np.zeros(PLANNER_STATE_SIZE), np.zeros(footstep_state_size(N))
        outs = []
        for i in range(int(seconds * 80)):
            t = i / 80
            ps, plan = planner_tick(PC, N, 0.32, ps, cmd, est[:], 1 / 80, t)
            for j in range(6):
                fs, fp = tick(fs, plan.pack(), est[:], t + j / 500, 1 / 500)
                outs.append((plan, fp))
            est.x += v_body / 80
            est.vx = v_body
        return outs

    def test_contact_feet_move_with_the_driving_velocity(self):
        # Eq. 5.30 read in G and Eq. 5.32-5.33 in contact: p moves by v_d dt, p_dot = v_d + p_dot_assistant.
        outs = self.run_ticks(command("stand", drive=0.8), 1.0, 0.8)
        (_, a), (_, b) = outs[-7], outs[-1]
        np.testing.assert_allclose(b.v_cmd, np.tile([0.8, 0.0, 0.0], (4, 1)), atol=1e-12)
        np.testing.assert_allclose(b.p_cmd[:, 0] - a.p_cmd[:, 0], 0.8 * 6 / 500, atol=1e-12)
        np.testing.assert_allclose(b.p_cmd[:, 2], 0.0, atol=1e-12)
        np.testing.assert_allclose(b.a_cmd, np.tile(outs[-1][0].a_drive, (4, 1)), atol=1e-12)
        plan = outs[-1][0]
        assist = assistant()
        assist[A_V_ASSIST:] = np.arange(12) / 100
        _, fp = tick(np.zeros(footstep_state_size(N)), plan.pack(), standing_estimate(), plan.t_plan, 1 / 500,
                     assist=assist)
        np.testing.assert_allclose(fp.v_cmd, plan.v_drive + assist[A_V_ASSIST:].reshape(4, 3), atol=1e-15)

    def test_landing_from_estimate_moves_the_target_with_the_body(self):
        # A trot plan, then one tick with the body 5 cm to the left of where the plan has it: the swing
        # legs' landing targets (R frame, from the planned shoulder) move by those 5 cm with the option,
        # and not without it.
        est = standing_estimate()
        ps, fs = np.zeros(PLANNER_STATE_SIZE), np.zeros(footstep_state_size(N))
        for i in range(12):  # 0.15 s: one diagonal is in the first half of its swing
            ps, plan = planner_tick(PC, N, 0.32, ps, command("trot"), est, 1 / 80, i / 80)
            fs, _ = tick(fs, plan.pack(), est, i / 80, 1 / 80)
        moved = EstimatedState(est.copy())
        moved.y += 0.05
        lands = [tick(fs, plan.pack(), moved[:], 12 / 80, 1 / 80, FootstepConfig(landing_from_estimate=flag))[0]
                 [S_LAND:S_LAND + 12].reshape(4, 3) for flag in (False, True)]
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
        self.assertTrue(np.isfinite(outs[-1][1].p_ref).all())

    def test_p_ref_starts_where_the_feet_command_is_one_step_later(self):
        # Eq. 5.31: the feet command is the body command plus P_ref's first point. P_ref comes from the
        # plan's own leg timeline (feet_trajectory), the command from its sub-phases run on (phase_at):
        # a tick one plan step dt after t_plan commands each leg at X_ref[0]'s body + P_ref[0] (the
        # legs that touch down or lift off within that step aside: there the measured wheel decides).
        est = EstimatedState(standing_estimate())
        ps, fs = np.zeros(PLANNER_STATE_SIZE), np.zeros(footstep_state_size(N))
        checked = np.zeros(2, dtype=int)  # stance, swing legs compared
        for i in range(80):
            ps, plan = planner_tick(PC, N, 0.32, ps, command("trot", drive=0.3, step=0.2), est[:], 1 / 80, i / 80)
            fs, fp = tick(fs, plan.pack(), est[:], i / 80, 1 / 500)
            then, later = tick(fs, plan.pack(), est[:], plan.t_plan + plan.dt, plan.dt)
            same = (then[S_CONTACT:S_CONTACT + 4] > 0.5) == (plan.contact > 0.5)
            if i >= 40:  # the gait has started
                np.testing.assert_allclose(later.p_cmd[same], (plan.x_ref[0, X_P:X_P + 3] + fp.p_ref[0])[same],
                                           atol=1e-12)
                checked += [int((same & (plan.contact > 0.5)).sum()), int((same & (plan.contact < 0.5)).sum())]
            est.x += 0.5 / 80
            est[CONTACT_POINTS] = (fp.p_cmd * [1.0, 1.0, 0.0]).ravel()
        self.assertTrue((checked > 20).all(), checked)

    def test_update_takes_the_feet_from_finite_encoders(self):
        legs, fc = pack_leg_geometry(GEOM), pack_footstep_config(FC)
        est = standing_estimate(0.3)
        _, plan = planner_tick(PC, N, 0.3, np.zeros(PLANNER_STATE_SIZE), command("trot", 0.5), est, 0.0125, 0.0)
        vec, state, assist = plan.pack(), np.zeros(footstep_state_size(N)), assistant(0.05)
        q = np.random.default_rng(7).uniform(-1.0, 1.0, 12)
        bad = q.copy()
        bad[4] = np.nan
        feet = touchdown_points(legs, GEOM.r, GEOM.b_end, est, q)
        for angles, has_q, has_feet in ((q, True, True), (bad, True, False), (q, False, False)):
            got = footstep_update(fc, P_SH, legs, GEOM.r, GEOM.b_end, state, vec, est, assist, angles, has_q, N, 0.01,
                                  0.002, NO_TARGET)
            want = footstep_tick(fc, P_SH, state, vec, est, assist, N, 0.01, 0.002, feet if has_feet else NO_FEET,
                                 has_feet, NO_TARGET)
            for g, w in zip(got, want, strict=True):
                np.testing.assert_array_equal(g, w)
        self.assertFalse(np.array_equal(footstep_update(fc, P_SH, legs, GEOM.r, GEOM.b_end, state, vec, est, assist, q,
                                                        True, N, 0.01, 0.002, NO_TARGET)[0],
                                        footstep_tick(fc, P_SH, state, vec, est, assist, N, 0.01, 0.002, NO_FEET,
                                                      False, NO_TARGET)[0]))


# The frozen record (tests/data/footstep_ticks.npz): made once, before the numpy twins were deleted,
# by running `frozen_inputs` through footstep_kernels.footstep_tick_k of commit 8b4a7f8 and keeping
# state[:S_P_REF] and the FeetPlan vector every 90th tick (what FrozenTicksTest compares).
OTHER_CFG = FootstepConfig(landing_from_estimate=True, landing_offset=[0.01, -0.02, 0.03], lift_shape=-1.0,
                           land_shape=2.5, xy_finish=0.6, reanchor_distance=0.02)
TUCK = np.array([0.02, -0.01, 0.12])
FROZEN_CASES = {"trot": (FC, command("trot", 0.8, 0.3, 0.3), 0.0, NO_TARGET, 0),
                "walk": (OTHER_CFG, command("walk", 0.5, 0.2, -0.4), 0.0, NO_TARGET, 1),
                "flight": (FC, command("pronk", 1.0), 1.0, TUCK, 2),
                "landing": (FC, command("pronk", 1.0), 2.0, TUCK, 2)}


def frozen_inputs(cmd: np.ndarray, behavior: float, seed: int):
    """Planner ticks at 80 Hz, footstep ticks at 500 Hz, an estimate that drives, turns and is disturbed,
    random assistant commands, measured feet half of the ticks: (plan, estimate, assist, feet, t)."""
    rng = np.random.default_rng(seed)
    est = EstimatedState(initial_estimate())
    est.z = 0.3
    cps = P_SH.copy()
    cps[:, 2] = 0.0
    ps, t = np.zeros(PLANNER_STATE_SIZE), 0.0
    for i in range(120):
        ps, plan = planner_tick(PC, N, 0.3, ps, cmd, est[:], 1 / 80, i / 80)
        plan.behavior = behavior
        vec = plan.pack()
        for _ in range(6):
            est[CONTACT_POINTS] = (cps + rng.normal(0.0, 0.01, (4, 3))).ravel()
            est[VELOCITY], est[ANGULAR_VELOCITY_G] = rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.3, 3)
            assist = np.concatenate([rng.uniform(0.0, 0.12, 4), rng.normal(0.0, 0.1, 12)])
            feet = None if rng.uniform() < 0.5 else cps + rng.normal(0.0, 0.01, (4, 3))
            yield vec, est[:].copy(), assist, feet, t
            t += 1 / 500
        est.x += 0.8 / 80
        est.yaw += 0.3 / 80
        cps += [0.8 / 80, 0.0, 0.0]


class FrozenTicksTest(unittest.TestCase):
    """Regression anchor: closed sequences of ticks (stepping with two configs, a jump's flight and its
    landing) against the record of the kernel as it was; a difference in any branch would grow."""

    def test_ticks_match_the_record(self):
        record = np.load(Path(__file__).parent / "data" / "footstep_ticks.npz")
        for name, (cfg, cmd, behavior, target, seed) in FROZEN_CASES.items():
            fc, s, rows, swings = pack_footstep_config(cfg), np.zeros(footstep_state_size(N)), [], 0
            for k, (vec, est, assist, feet, t) in enumerate(frozen_inputs(cmd, behavior, seed)):
                s, out = footstep_tick(fc, P_SH, s, vec, est, assist, N, t, 1 / 500, NO_FEET if feet is None else feet,
                                       feet is not None, target)
                swings += int(np.sum(s[S_CONTACT:S_CONTACT + 4] < 0.5))
                if k % 90 == 89:
                    rows.append(np.concatenate([s[:S_P_REF], out]))
            self.assertGreater(swings, 100, name)  # the swing branches ran
            np.testing.assert_allclose(np.array(rows), record[name], atol=1e-12, rtol=0.0, err_msg=name)


if __name__ == "__main__":
    unittest.main()
