"""Stand/hold computes its command only when read (issue 10), and the arbiter reads it only when it
may use it: the command read at any tick, after any stretch unread, equals the eager computation
(`start_ramp`, `update_goal`, `targets` and the wheel integrator `hold_tick`, tick by tick), and the
arbiter leaves it unread in locomotion past the blend. Stand/hold's targets against independent
sources (finite differences of the ramp and of model/kinematics.touchdown_point for the stance
Jacobian, rolling_radius and the URDF damping for the wheels); the arbiter's `check_command` on
commands whose verdict is known by construction."""

from __future__ import annotations

import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from hybrid_drake.config.controller_config import StandHoldConfig, WheelConfig
from hybrid_drake.control.arbiter import GAIN_MAX, CommandArbiter, check_command
from hybrid_drake.control.stand_hold import (
    RAMP_HEIGHT,
    RAMP_Q_GOAL,
    RAMP_Q_START,
    RAMP_SIZE,
    RAMP_T0,
    RAMP_TAU_GOAL,
    SAMPLE_SIZE,
    SAMPLE_WHEEL_Q,
    StandHold,
    hold_tick,
    smoothstep,
)
from hybrid_drake.model import kinematics
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.contact_velocity import rolling_radius
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")
RATE, WHEEL_AMPLITUDE, WHEEL_FREQUENCY = 500.0, 3.0, 2.0  # the measured wheels swing: the anti-windup acts


def command() -> np.ndarray:
    cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    cmd.v_drive_x, cmd.v_yaw, cmd.height_off = 1.0, 0.4, -0.02
    return cmd[:]


def build_hold(log_every_tick: bool):
    builder = DiagramBuilder()
    hold = builder.AddSystem(StandHold(ROBOT, StandHoldConfig(stand_up_duration=0.2), RATE, WheelConfig()))
    builder.Connect(builder.AddSystem(ConstantVectorSource(command())).get_output_port(),
                    hold.GetInputPort("modified_command"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.tile(ROBOT.params.rest_pose, 4))).get_output_port(),
                    hold.GetInputPort("leg_joint_position"))
    wheels = builder.AddSystem(Sine(np.full(4, WHEEL_AMPLITUDE), np.full(4, WHEEL_FREQUENCY), np.zeros(4), 4))
    builder.Connect(wheels.get_output_port(0), hold.GetInputPort("wheel_position"))
    log = LogVectorOutput(hold.GetOutputPort("joint_desired_state"), builder, 1.0 / RATE) if log_every_tick else None
    diagram = builder.Build()
    return diagram, hold, log


def eager_reference(hold: StandHold, until: float) -> tuple[np.ndarray, np.ndarray]:
    """What the block computed every tick before issue 10 (the command every tick, the wheel angles
    integrated from the rates it sends), over the ticks before `until` (Simulator.AdvanceTo(until)
    leaves the update at `until` for the next step)."""
    cmd, dt = command(), 1.0 / RATE
    ramp, sample = None, np.zeros(SAMPLE_SIZE)
    for k in range(int(round(until * RATE)) + 1):
        t = k * dt
        if t > until - 1e-9:
            break
        ramp = hold.start_ramp(t, np.tile(ROBOT.params.rest_pose, 4), cmd) if ramp is None \
            else hold.update_goal(ramp, cmd)
        desired, tau = hold.targets(t, ramp, cmd)
        measured = WHEEL_AMPLITUDE * np.sin(WHEEL_FREQUENCY * t) * np.ones(4)
        holding = smoothstep((t - ramp[RAMP_T0]) / hold._cfg.stand_up_duration)[0] >= 1.0
        sample = hold_tick(holding, t, ramp, cmd, hold._tick_consts, sample, measured)
        desired[3:16:4] = sample[SAMPLE_WHEEL_Q:]
    return desired, tau


class HoldOnDemandTest(unittest.TestCase):
    def test_read_after_any_unread_stretch_equals_the_eager_computation(self):
        for until in (0.1, 0.5, 1.3):  # standing up, just after, long after (the integrator clamping)
            diagram, hold, _ = build_hold(log_every_tick=False)
            sim = Simulator(diagram)
            sim.AdvanceTo(until)
            ctx = hold.GetMyContextFromRoot(sim.get_context())
            desired = hold.GetOutputPort("joint_desired_state").Eval(ctx)
            tau = hold.GetOutputPort("joint_feedforward_torque").Eval(ctx)
            ref_desired, ref_tau = eager_reference(hold, until)
            np.testing.assert_allclose(desired, ref_desired, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(tau, ref_tau, rtol=1e-12, atol=1e-12)
            # the wheel integrator was clamped to the measured angle on this path
            if until > 1.0:
                measured = WHEEL_AMPLITUDE * np.sin(WHEEL_FREQUENCY * (round(until * RATE) - 1) / RATE)  # last tick
                self.assertAlmostEqual(abs(desired[3] - measured), WheelConfig().integrator_limit, places=9)

    def test_reading_every_tick_changes_nothing(self):
        read, hold_r, log = build_hold(log_every_tick=True)
        unread, hold_u, _ = build_hold(log_every_tick=False)
        sims = [Simulator(read), Simulator(unread)]
        for sim in sims:
            sim.AdvanceTo(0.7)
        a = hold_r.GetOutputPort("joint_desired_state").Eval(hold_r.GetMyContextFromRoot(sims[0].get_context()))
        b = hold_u.GetOutputPort("joint_desired_state").Eval(hold_u.GetMyContextFromRoot(sims[1].get_context()))
        np.testing.assert_array_equal(a, b)
        self.assertGreater(log.FindLog(sims[0].get_context()).num_samples(), 300)

    def test_before_the_first_tick_the_resting_pose(self):
        diagram, hold, _ = build_hold(log_every_tick=False)
        ctx = hold.GetMyContextFromRoot(diagram.CreateDefaultContext())
        desired = hold.GetOutputPort("joint_desired_state").Eval(ctx)
        np.testing.assert_array_equal(desired[:16].reshape(4, 4)[:, :3].ravel(), np.tile(ROBOT.params.rest_pose, 4))
        np.testing.assert_array_equal(desired[16:], 0.0)
        np.testing.assert_array_equal(hold.GetOutputPort("joint_feedforward_torque").Eval(ctx), 0.0)


def stance_jacobian(q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d p_cp / d q (4, 3, 3) by central differences of model/kinematics.touchdown_point."""
    geom = ROBOT.leg_geometry
    J = np.empty((4, 3, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        J[:, :, j] = (kinematics.touchdown_point(geom, q + dq) - kinematics.touchdown_point(geom, q - dq)) / (2 * h)
    return J


class TargetsTest(unittest.TestCase):
    def test_standing_up_and_holding_against_independent_sources(self):
        """`targets` (the kernel `hold_targets`) for random commands and ramps, both feed-forwards on and
        off, bad commands: always finite and within limits. Standing up: the legs start at q_start and
        move at the rate of the ramp (central differences in time), the wheels still, the torques the
        gravity feed-forward -J^T (0, 0, m g / 4) with J from the kinematics by finite differences.
        Holding: the goal pose with its feed-forward, J qdot = (0, 0, -height_rate), and wheel rates
        that roll each wheel at v - yaw_rate y (rolling_radius), with the URDF damping times the rate."""
        rng = np.random.default_rng(8)
        rest = np.tile(ROBOT.params.rest_pose, 4)
        geom = ROBOT.leg_geometry
        wheel_y = geom.hip_offsets[:, 1] + geom.l1
        fz = ROBOT.total_mass * 9.81 / 4
        v_max, tau_max = ROBOT.velocity_limits, ROBOT.effort_limits
        lo, hi = (np.concatenate([lim, np.full((4, 1), np.inf * sgn)], axis=1).ravel()
                  for lim, sgn in zip(ROBOT.leg_position_limits, (-1, 1), strict=True))
        leg = np.arange(N_JOINTS) % 4 != 3
        holds = [StandHold(ROBOT, StandHoldConfig(), RATE, WheelConfig()),
                 StandHold(ROBOT, StandHoldConfig(gravity_feedforward=False), RATE, WheelConfig(feedforward=False))]
        duration = StandHoldConfig().stand_up_duration
        checked = {"up": 0, "hold": 0}
        for i in range(300):
            hold, feedforward = holds[i % 2], i % 2 == 0
            cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
            cmd.v_drive_x, cmd.v_yaw = rng.uniform(-3.0, 3.0), rng.uniform(-2.0, 2.0)
            cmd.height_off, cmd.height_rate = rng.uniform(-0.08, 0.05), rng.choice([0.0, rng.uniform(-0.3, 0.3)])
            c = cmd[:]
            if i % 11 == 0:
                c[rng.integers(0, MODIFIED_COMMAND_SIZE)] = rng.choice([np.nan, np.inf])
            if i % 13 == 0:
                c[5] = 1e6  # a wheel rate past its limit
            ramp = hold.start_ramp(0.0, rest + rng.uniform(-0.2, 0.2, 12), c)
            self.assertEqual(len(ramp), RAMP_SIZE)
            t = rng.choice([0.0, rng.uniform(0.01, 0.99), 1.0, rng.uniform(1.0, 5.0)])
            desired, tau = hold.targets(t, ramp, c)
            q_d, v_d = desired[:N_JOINTS], desired[N_JOINTS:]
            self.assertTrue(np.all(np.isfinite(desired)) and np.all(np.isfinite(tau)), i)
            self.assertTrue(np.all((q_d >= lo) & (q_d <= hi)), i)
            self.assertTrue(np.all(np.abs(v_d) <= v_max) and np.all(np.abs(tau) <= tau_max), i)
            if not np.all(np.isfinite(ramp[RAMP_HEIGHT:])):  # an infinite height command: no goal pose
                continue
            cf = ModifiedCommand(np.where(np.isfinite(c), c, 0.0))  # non-finite entries count as 0
            q_goal = ramp[RAMP_Q_GOAL:RAMP_TAU_GOAL].reshape(4, 3)
            if t >= duration:
                checked["hold"] += 1
                np.testing.assert_array_equal(q_d[leg], q_goal.ravel())
                np.testing.assert_array_equal(tau[leg], np.clip(ramp[RAMP_TAU_GOAL:], -tau_max[leg], tau_max[leg]))
                J_v = np.einsum("lij,lj->li", stance_jacobian(q_goal), v_d[leg].reshape(4, 3))
                np.testing.assert_allclose(J_v, np.tile([0.0, 0.0, -cf.height_rate], (4, 1)), atol=1e-8)
                rate = -(cf.v_drive_x - cf.v_yaw * wheel_y) / rolling_radius(geom, q_goal[:, 0], 0.0)
                np.testing.assert_allclose(v_d[3::4], np.clip(rate, -v_max[3::4], v_max[3::4]), rtol=1e-12, atol=1e-12)
                damping = ROBOT.joint_damping[3::4] if feedforward else np.zeros(4)
                want = np.clip(damping * rate, -tau_max[3::4], tau_max[3::4])
                np.testing.assert_allclose(tau[3::4], want, rtol=1e-12, atol=1e-15)
            else:
                checked["up"] += 1
                np.testing.assert_array_equal(v_d[~leg], 0.0)
                np.testing.assert_array_equal(tau[~leg], 0.0)
                q_start = ramp[RAMP_Q_START:RAMP_HEIGHT]
                # Legs whose ramp passes a joint limit (the random start may lie beyond one) are clamped
                # there; the rate and torque checks are for the others.
                free = np.repeat(np.all(((q_d[leg] > lo[leg]) & (q_d[leg] < hi[leg])).reshape(4, 3), axis=1), 3)
                if t == 0.0:
                    np.testing.assert_array_equal(q_d[leg], np.clip(q_start, lo[leg], hi[leg]))
                    np.testing.assert_array_equal(v_d[leg], 0.0)
                else:
                    dt = 1e-6
                    rate = (hold.targets(t + dt, ramp, c)[0][:N_JOINTS] - hold.targets(t - dt, ramp, c)[0][:N_JOINTS])
                    np.testing.assert_allclose(v_d[leg][free], rate[leg][free] / (2 * dt), atol=1e-6)
                J = stance_jacobian(q_d[leg].reshape(4, 3))
                want = -np.einsum("lij,i->lj", J, [0.0, 0.0, fz]) if feedforward else np.zeros((4, 3))
                np.testing.assert_allclose(tau[leg][free], want.ravel()[free], atol=1e-6)
        self.assertGreater(min(checked.values()), 50)


class CountingSource(LeafSystem):
    """A constant vector whose output calc counts its evaluations (in a list the test owns)."""

    def __init__(self, value: np.ndarray, counter: list[int]):
        super().__init__()
        self._value = np.asarray(value, dtype=float)

        def calc(context, out: BasicVector) -> None:
            counter[0] += 1
            out.SetFromVector(self._value)

        self.DeclareVectorOutputPort("y", len(self._value), calc)


class ArbiterReadsHoldOnlyWhenNeededTest(unittest.TestCase):
    def test_hold_unread_in_locomotion_past_the_blend(self):
        handover, stand_up = 0.05, 0.02
        arbiter = CommandArbiter(ROBOT, {}, RATE, 0.0, stand_up_s=stand_up, handover_s=handover)
        builder = DiagramBuilder()
        arb = builder.AddSystem(arbiter)
        q = np.concatenate([np.tile(ROBOT.params.rest_pose, (4, 1)), np.zeros((4, 1))], axis=1).ravel()
        counter = [0]
        gains = np.concatenate([np.full(N_JOINTS, 3.0), np.full(N_JOINTS, 1.0)])
        for source in ("hold", "locomotion"):
            values = {"joint_desired_state": np.concatenate([q, np.zeros(N_JOINTS)]),
                      "joint_feedforward_torque": np.zeros(N_JOINTS),
                      "contact_schedule": np.array([1.0] * 4 + [-1.0] * 4), "joint_gains": gains}
            for port, value in values.items():
                system = CountingSource(value, counter) if (source, port) == ("hold", "joint_desired_state") \
                    else ConstantVectorSource(value)
                builder.Connect(builder.AddSystem(system).get_output_port(0), arb.GetInputPort(f"{source}_{port}"))
        for name, value in (("modified_command", np.zeros(MODIFIED_COMMAND_SIZE)), ("wheel_position", np.zeros(4)),
                            ("leg_joint_position", np.tile(ROBOT.params.rest_pose, 4))):
            builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(), arb.GetInputPort(name))
        sim = Simulator(builder.Build())
        sim.AdvanceTo(stand_up + handover - 1e-9)
        read_until_blend_end = counter[0]
        self.assertGreaterEqual(read_until_blend_end, int((stand_up + handover) * RATE))  # read every tick so far
        sim.AdvanceTo(0.3)
        self.assertLessEqual(counter[0] - read_until_blend_end, 1)  # then no more
        ctx = arb.GetMyContextFromRoot(sim.get_context())
        self.assertEqual(arb.GetOutputPort("controller_mode").Eval(ctx)[0], 1.0)


class CheckCommandTest(unittest.TestCase):
    def test_codes_of_commands_built_within_beyond_and_without_numbers(self):
        """Random commands within every limit pass (0); one entry moved past its limit (well beyond the
        1e-9 tolerance) or a gain outside [0, GAIN_MAX] is out of limits (2); a non-finite entry
        anywhere is non-finite (1), also when another entry is out of limits."""
        lo, hi = ROBOT.leg_position_limits
        q_lo = np.concatenate([lo, np.full((4, 1), -np.inf)], axis=1).ravel()
        q_hi = np.concatenate([hi, np.full((4, 1), np.inf)], axis=1).ravel()
        v_max, tau_max = ROBOT.velocity_limits, ROBOT.effort_limits
        g_max = np.r_[np.full(N_JOINTS, GAIN_MAX[0]), np.full(N_JOINTS, GAIN_MAX[1])]

        def check(desired: np.ndarray, tau: np.ndarray, gains: np.ndarray) -> int:
            return check_command(desired, tau, q_lo, q_hi, v_max, tau_max, gains, *GAIN_MAX)

        rng = np.random.default_rng(4)
        for i in range(300):
            desired = np.r_[rng.uniform(np.clip(q_lo, -3, 3), np.clip(q_hi, -3, 3)), rng.uniform(-v_max, v_max)]
            tau, gains = rng.uniform(-tau_max, tau_max), rng.uniform(0.0, g_max)
            if i % 10 == 0:  # exactly at the limits
                desired[:N_JOINTS] = np.where(np.isfinite(q_hi), q_hi, 1e6)
                desired[N_JOINTS:], tau, gains = -v_max, tau_max, g_max
            self.assertEqual(check(desired, tau, gains), 0, i)
            bad = [a.copy() for a in (desired, tau, gains)]
            j, k, sign = rng.choice(np.flatnonzero(np.isfinite(q_hi))), rng.integers(0, 2 * N_JOINTS), (-1) ** i
            kind = i % 5
            if kind == 0:  # a leg joint's angle
                bad[0][j] = (q_hi[j] + 1e-6) if sign > 0 else (q_lo[j] - 1e-6)
            elif kind == 1:  # a rate
                bad[0][N_JOINTS + j] = sign * (v_max[j] + 1e-6)
            elif kind == 2:
                bad[1][j] = sign * (tau_max[j] + 1e-6)
            else:  # a gain below 0 or above its maximum
                bad[2][k] = -1e-6 if kind == 3 else g_max[k] + 1e-6
            self.assertEqual(check(*bad), 2, i)
            nan = rng.choice([np.nan, np.inf, -np.inf])
            which, j = rng.integers(0, 3), rng.integers(0, N_JOINTS)
            bad[which][j] = nan
            self.assertEqual(check(*bad), 1, i)
        within = np.r_[np.where(np.isfinite(q_hi), q_hi + 5e-10, 1e9), np.zeros(N_JOINTS)]  # inside the tolerance
        self.assertEqual(check(within, np.zeros(N_JOINTS), np.zeros(2 * N_JOINTS)), 0)


if __name__ == "__main__":
    unittest.main()
