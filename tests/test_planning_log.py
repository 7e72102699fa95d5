"""A frozen log of the planning chain (thesis 5.1.1-5.1.3, 5.3) as it runs in the diagram: the input
modifier, the trajectory and contact planner and the driving assistant in a closed loop of 400 ticks
at 80 Hz (trot and walk at a varying dynamic character, a yaw rate, pose offsets, a stepping command,
the assistant's gait fed back, and a jump through its phases), against tests/data/planning_loop.npz.

A regression anchor, not a check of the math (the other planner tests check that against closed forms
and invariants): it holds the kernels bit for bit to what they computed when their numpy twins were
deleted (issue 23). The file was written once by this loop (run as a script, with the kernels' names
of then) from the code of commit 8b4a7f8, every 25th tick kept: per tick the modified command, the
planner state, the packed BodyPlan, the assistant's state, command, gait and log, concatenated."""

from __future__ import annotations

import unittest
from pathlib import Path

import numpy as np

from hybrid_drake.config.controller_config import InputModifierConfig
from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.config.locomotion_config import AssistantConfig, PlannerConfig
from hybrid_drake.model.commands import GAIT_NAMES, MODIFIED_COMMAND_SIZE, USER_COMMAND_SIZE, UserCommand
from hybrid_drake.model.estimated_state import CONTACT_POINTS, EstimatedState, initial_estimate
from hybrid_drake.model.kinematics import inverse_kinematics
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.planning.contact_planner import pack_gait_config, pack_gaits
from hybrid_drake.planning.driving_assistant import STATE_SIZE, assistant_tick, pack_assistant_config
from hybrid_drake.planning.footstep_kernels import pack_leg_geometry, shoulders
from hybrid_drake.planning.input_modifier import modify, pack_modifier_config
from hybrid_drake.planning.trajectory_contact_system import (
    PLANNER_STATE_SIZE,
    pack_planner_config,
    planner_tick_packed,
)

DATA = Path(__file__).parent / "data" / "planning_loop.npz"
N, DT, TICKS, KEEP = 10, 1 / 80, 400, 25


def _user(i: int) -> np.ndarray:
    u = UserCommand(np.zeros(USER_COMMAND_SIZE))
    u.gait = GAIT_NAMES.index("trot" if i % 100 < 70 else "walk")
    u.gait_character = 0.5 + 0.4 * np.sin(i / 30)
    u.drive_vx = 0.8
    u.step_vx = 0.3 if 150 <= i < 190 else 0.0
    u.yaw_rate = 0.5 * np.sin(i / 20)
    u.jump_time = -1.0
    u.pitch_off, u.height_off = 0.1 * np.sin(i / 40), -0.03 if i > 200 else 0.0
    if i >= 300:
        u.behavior, u.jump_height, u.jump_time = 1.0, 0.15, 300 / 80
    return u[:]


def run_loop(acfg: AssistantConfig, rng: np.random.Generator) -> np.ndarray:
    """The closed loop; the estimate drifts forward with noise on the attitude, height and vz."""
    robot = RobotModel.load("wheeled_mini_cheetah")
    geom, pc = robot.leg_geometry, PlannerConfig()
    p_sh = np.ascontiguousarray(shoulders(geom))
    mc, packed = pack_modifier_config(InputModifierConfig()), pack_planner_config(pc)
    k_args = (pack_assistant_config(acfg), pack_gait_config(pc), pack_gaits(), pack_leg_geometry(geom), geom.r,
              geom.b_end, p_sh)
    est = EstimatedState(initial_estimate())
    est.z = 0.3
    est[CONTACT_POINTS] = (p_sh * [1, 1, 0]).ravel()
    ps, assist, mod = np.zeros(PLANNER_STATE_SIZE), np.zeros(STATE_SIZE), np.zeros(MODIFIED_COMMAND_SIZE)
    stand = p_sh.copy()
    stand[:, 2] = -0.3
    q0 = inverse_kinematics(geom, stand - geom.hip_offsets)[0].ravel()
    gait, log = None, []
    for i in range(TICKS):
        mod = modify(mc, mod, _user(i), DT)
        ps, plan = planner_tick_packed(pc, N, 0.3, ps, mod, est[:], DT, i / 80, None if i < 100 else gait,
                                       JumpConfig(), None, packed)
        est.roll, est.pitch, est.yaw = rng.normal(0.0, 0.05, 3)
        est.x, est.y = est.x + 0.01, est.y
        est.vz, est.z = rng.normal(0.0, 0.2), 0.3 + rng.normal(0.0, 0.01)
        q = q0 + rng.normal(0.0, 0.05, 12)
        assist, command, gait, alog = assistant_tick(*k_args, assist, est[:], q, plan, mod, N, DT, 0.06)
        log.append(np.concatenate([mod, ps, plan, assist, command, gait, alog]))
    return np.array(log)


class FrozenLogTest(unittest.TestCase):
    def test_planning_chain_is_bit_identical_to_the_frozen_log(self):
        frozen = np.load(DATA)
        rng = np.random.default_rng(5)  # one generator through both runs, as when the log was written
        for name, acfg in (("loop0", AssistantConfig()),
                           ("loop1", AssistantConfig(period_rule="printed", turn_feedforward=False, k_p=0.7))):
            np.testing.assert_array_equal(run_loop(acfg, rng)[::KEEP], frozen[name], err_msg=name)


if __name__ == "__main__":
    unittest.main()
