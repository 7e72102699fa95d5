"""Stand/hold computes its command only when read (issue 10), and the arbiter reads it only when it
may use it: the command read at any tick, after any stretch unread, equals the eager computation
(the plain functions `start_ramp`, `update_goal`, `targets`, `integrate_wheel` tick by tick), and
the arbiter leaves it unread in locomotion past the blend; the arbiter's check kernel against
`check_command`."""

from __future__ import annotations

import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from hybrid_drake.config.controller_config import StandHoldConfig, WheelConfig
from hybrid_drake.control.arbiter import GAIN_MAX, CommandArbiter, check_command, check_command_kernel
from hybrid_drake.control.stand_hold import StandHold, integrate_wheel
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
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
    """What the block computed every tick before issue 10 (its plain functions, in its old order), over
    the ticks before `until` (Simulator.AdvanceTo(until) leaves the update at `until` for the next step)."""
    cmd, dt = command(), 1.0 / RATE
    ramp, wheel_q = None, np.zeros(4)
    for k in range(int(round(until * RATE)) + 1):
        t = k * dt
        if t > until - 1e-9:
            break
        ramp = hold.start_ramp(t, np.tile(ROBOT.params.rest_pose, 4), cmd) if ramp is None \
            else hold.update_goal(ramp, cmd)
        desired, tau = hold.targets_reference(t, ramp, cmd)
        measured = WHEEL_AMPLITUDE * np.sin(WHEEL_FREQUENCY * t) * np.ones(4)
        wheel_q = integrate_wheel(wheel_q, desired[16 + 3::4], measured, dt, WheelConfig().integrator_limit)
        desired[3:16:4] = wheel_q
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


class TargetsKernelTest(unittest.TestCase):
    def test_kernel_equals_the_numpy_reference(self):
        """`targets` (kernel) against `targets_reference` (numpy, kinematics.jacobian): standing up, holding,
        changing height, driving and turning, bad commands, both feed-forwards off."""
        rng = np.random.default_rng(8)
        rest = np.tile(ROBOT.params.rest_pose, 4)
        holds = [StandHold(ROBOT, StandHoldConfig(), RATE, WheelConfig()),
                 StandHold(ROBOT, StandHoldConfig(gravity_feedforward=False), RATE, WheelConfig(feedforward=False))]
        for i in range(300):
            hold = holds[i % 2]
            cmd = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
            cmd.v_drive_x, cmd.v_yaw = rng.uniform(-3.0, 3.0), rng.uniform(-2.0, 2.0)
            cmd.height_off, cmd.height_rate = rng.uniform(-0.08, 0.05), rng.choice([0.0, rng.uniform(-0.3, 0.3)])
            c = cmd[:]
            if i % 11 == 0:
                c[rng.integers(0, MODIFIED_COMMAND_SIZE)] = rng.choice([np.nan, np.inf])
            if i % 13 == 0:
                c[5] = 1e6  # a wheel rate past its limit
            ramp = hold.start_ramp(0.0, rest + rng.uniform(-0.2, 0.2, 12), c)
            t = rng.choice([0.0, rng.uniform(0.0, 1.0), 1.0, rng.uniform(1.0, 5.0)])
            desired, tau = hold.targets(t, ramp, c)
            ref_desired, ref_tau = hold.targets_reference(t, ramp, c)
            np.testing.assert_allclose(desired, ref_desired, rtol=1e-12, atol=1e-12, err_msg=str(i))
            np.testing.assert_allclose(tau, ref_tau, rtol=1e-12, atol=1e-12, err_msg=str(i))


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


class CheckKernelTest(unittest.TestCase):
    def test_kernel_equals_check_command(self):
        lo, hi = ROBOT.leg_position_limits
        q_lo = np.concatenate([lo, np.full((4, 1), -np.inf)], axis=1).ravel()
        q_hi = np.concatenate([hi, np.full((4, 1), np.inf)], axis=1).ravel()
        v_max, tau_max = ROBOT.velocity_limits, ROBOT.effort_limits
        rng = np.random.default_rng(4)
        codes = set()
        for i in range(600):
            desired = np.concatenate([rng.uniform(q_lo.clip(-3, 3) - 0.02, q_hi.clip(-3, 3) + 0.02),
                                      rng.uniform(-1.02, 1.02, N_JOINTS) * v_max])
            tau = rng.uniform(-1.02, 1.02, N_JOINTS) * tau_max
            gains = np.concatenate([rng.uniform(-1.0, GAIN_MAX[0] + 1.0, N_JOINTS),
                                    rng.uniform(-0.1, GAIN_MAX[1] + 0.1, N_JOINTS)])
            if i % 3:  # mostly within limits, so every branch is reached
                desired = np.clip(desired, np.concatenate([q_lo, -v_max]), np.concatenate([q_hi, v_max]))
                tau, gains = np.clip(tau, -tau_max, tau_max), np.clip(gains, 0.0, GAIN_MAX[0] * (np.arange(32) < 16)
                                                                       + GAIN_MAX[1] * (np.arange(32) >= 16))
            if i % 7 == 0:
                (desired, tau, gains)[i % 3][rng.integers(0, 16)] = rng.choice([np.nan, np.inf, -np.inf])
            if i % 5 == 0:
                desired[rng.integers(0, 32)] += rng.choice([-1.0, 1.0]) * 50.0
            expected = check_command(desired, tau, q_lo, q_hi, v_max, tau_max, gains)
            codes.add(expected)
            self.assertEqual(check_command_kernel(desired, tau, gains, q_lo, q_hi, v_max, tau_max, *GAIN_MAX),
                             expected, i)
        self.assertEqual(codes, {0, 1, 2})


if __name__ == "__main__":
    unittest.main()
