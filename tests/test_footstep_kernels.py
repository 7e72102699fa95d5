"""The footstep planner's kernels (5.2) against the numpy planner."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.config.locomotion_config import FootstepConfig, PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES, MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import EstimatedState, initial_estimate
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.footstep_kernels import (
    footstep_tick_k,
    footstep_update_k,
    pack_footstep_config,
    pack_leg_geometry,
    touchdown_points,
)
from hybrid_drake.planning.footstep_planner import shoulders
from hybrid_drake.planning.footstep_system import footstep_state_size, footstep_tick, measured_feet
from hybrid_drake.planning.trajectory_contact_system import PLANNER_STATE_SIZE, planner_tick

N, ATOL = 10, 1e-11
PC = PlannerConfig()


def _command(gait: str, drive: float, step: float, yaw_rate: float, character: float = 0.5) -> np.ndarray:
    c = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    c.gait, c.gait_character = GAIT_NAMES.index(gait), character
    c.v_drive_x, c.v_step_x, c.v_yaw = drive, step, yaw_rate
    return c[:]


class FootstepKernelTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.geom = RobotModel.load("wheeled_mini_cheetah").leg_geometry
        cls.p_sh = np.ascontiguousarray(shoulders(cls.geom))

    def test_touchdown_points_match_measured_feet(self):
        rng = np.random.default_rng(1)
        legs = pack_leg_geometry(self.geom)
        for _ in range(50):
            est = initial_estimate()
            est[0:3], est[10:13] = rng.uniform(-1, 1, 3), rng.uniform(-0.5, 0.5, 3)
            q = rng.uniform(-1.5, 1.5, 12)
            np.testing.assert_allclose(touchdown_points(legs, self.geom.r, self.geom.b_end, est, q),
                                       measured_feet(self.geom, est, q), atol=1e-14, rtol=0.0)

    def test_update_kernel_takes_the_feet_from_finite_encoders(self):
        legs, fc, cfg = pack_leg_geometry(self.geom), pack_footstep_config(FootstepConfig()), FootstepConfig()
        est = initial_estimate()
        est[2], est[19:31] = 0.3, (self.p_sh - [0.0, 0.0, self.p_sh[0, 2]]).ravel()
        _, plan = planner_tick(PC, N, 0.3, np.zeros(PLANNER_STATE_SIZE), _command("trot", 0.5, 0.0, 0.0), est, 0.0125,
                               0.0)
        vec, state, assist = plan.pack(), np.zeros(footstep_state_size(N)), np.full(16, 0.05)
        q = np.random.default_rng(7).uniform(-1.0, 1.0, 12)
        bad = q.copy()
        bad[4] = np.nan
        for angles, has_q, feet in ((q, True, measured_feet(self.geom, est, q)), (bad, True, None), (q, False, None)):
            got = footstep_update_k(fc, self.p_sh, legs, self.geom.r, self.geom.b_end, state, vec, est, assist,
                                    angles, has_q, N, 0.01, 0.002, np.zeros(3))
            want = footstep_tick(cfg, self.p_sh, state, vec, est, assist, N, 0.01, 0.002, feet)
            for g, w in zip(got, want, strict=True):
                np.testing.assert_allclose(g, w, atol=1e-14, rtol=0.0)

    def _run(self, cfg: FootstepConfig, cmd: np.ndarray, behavior: float, jump_target: np.ndarray, seed: int):
        """Planner ticks at 80 Hz, footstep ticks at 500 Hz, an estimate that drives, turns and is
        disturbed; the reference and the kernel each on its own state. Returns the swing ticks seen."""
        rng = np.random.default_rng(seed)
        fc = pack_footstep_config(cfg)
        est = EstimatedState(initial_estimate())
        est.z = 0.3
        cps = self.p_sh.copy()
        cps[:, 2] = 0.0
        ps = np.zeros(PLANNER_STATE_SIZE)
        ref, ker = np.zeros(footstep_state_size(N)), np.zeros(footstep_state_size(N))
        swings, t = 0, 0.0
        for i in range(120):
            ps, plan = planner_tick(PC, N, 0.3, ps, cmd, est[:], 1 / 80, i / 80)
            plan.behavior = behavior
            vec = plan.pack()
            for _ in range(6):
                est[19:31] = (cps + rng.normal(0.0, 0.01, (4, 3))).ravel()
                est[3:6], est[13:16] = rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.3, 3)
                assist = np.concatenate([rng.uniform(0.0, 0.12, 4), rng.normal(0.0, 0.1, 12)])
                feet = None if rng.uniform() < 0.5 else cps + rng.normal(0.0, 0.01, (4, 3))
                ref, out_ref = footstep_tick(cfg, self.p_sh, ref, vec, est[:], assist, N, t, 1 / 500, feet, jump_target)
                ker, out_ker = footstep_tick_k(fc, self.p_sh, ker, vec, est[:], assist, N, t, 1 / 500,
                                               np.zeros((4, 3)) if feet is None else feet, feet is not None,
                                               jump_target)
                np.testing.assert_allclose(ker, ref, atol=ATOL, rtol=0.0)
                np.testing.assert_allclose(out_ker, out_ref, atol=ATOL, rtol=0.0)
                swings += int(np.sum(ref[40:44] < 0.5))
                t += 1 / 500
            est.x += 0.8 / 80
            est.yaw += 0.3 / 80
            cps += [0.8 / 80, 0.0, 0.0]
        return swings

    def test_trot_while_driving_and_turning(self):
        self.assertGreater(self._run(FootstepConfig(), _command("trot", 0.8, 0.3, 0.3), 0.0, np.zeros(3), 0), 100)

    def test_other_config_and_gait(self):
        cfg = FootstepConfig(landing_from_estimate=True, landing_offset=[0.01, -0.02, 0.03], lift_shape=-1.0,
                             land_shape=2.5, xy_finish=0.6, reanchor_distance=0.02)
        self.assertGreater(self._run(cfg, _command("walk", 0.5, 0.2, -0.4), 0.0, np.zeros(3), 1), 100)

    def test_jump_flight_and_landing(self):
        for behavior in (1.0, 2.0):
            self.assertGreater(self._run(FootstepConfig(), _command("pronk", 1.0, 0.0, 0.0), behavior,
                                         np.array([0.02, -0.01, 0.12]), 2), 100)


if __name__ == "__main__":
    unittest.main()
