"""The scenario's `sensors:` section reaches the simulated sensors (sim/sensors.py)."""

from __future__ import annotations

import tempfile
import textwrap
import unittest
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hybrid_drake.app.run import prepare
from hybrid_drake.config.scenario import PlantConfig
from hybrid_drake.config.sensors_config import JointEncoderNoise, SensorsConfig, WheelEncoderFilter
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.diagrams.simulation import build_simulation
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.sim.plant import add_plant, add_sensors, initial_state
from hybrid_drake.sim.sensors import JointEncoders, WheelEncoders, joint_encoder_sample, wheel_encoder_sample

SCENARIO = """
name: sensors
duration: 0.3
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
"""
T_SAMPLE = 0.2  # s: standing up, the body turns; an IMU tick (500 Hz)


def gyro_and_imu(text: str) -> tuple[np.ndarray, np.ndarray]:
    """(Drake gyroscope, IMU angular velocity) at one IMU sample of the scenario's simulation."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sensors.yaml"
        path.write_text(textwrap.dedent(text))
        p = prepare(path)
    sim = build_simulation(p.scenario, p.robot, p.config)
    simulator = Simulator(sim.diagram)
    context = simulator.get_mutable_context()
    initial_state(sim.plant, sim.plant.GetMyMutableContextFromRoot(context), p.robot)
    simulator.Initialize()
    # Just after the tick at T_SAMPLE, before the next plant step, the IMU's sample and the
    # gyroscope's output describe the same plant state.
    simulator.AdvanceTo(T_SAMPLE + 1e-4)
    gyro = sim.diagram.GetSubsystemByName("gyroscope")
    truth = gyro.get_measurement_output_port().Eval(gyro.GetMyContextFromRoot(context))
    imu = sim.diagram.GetSubsystemByName("imu")
    return truth, imu.GetOutputPort("imu_angular_velocity").Eval(imu.GetMyContextFromRoot(context))


class ScenarioSensorsTest(unittest.TestCase):
    def test_gyro_noise_and_bias_from_the_scenario(self):
        truth, measured = gyro_and_imu(SCENARIO + "sensors: {imu: {gyro_noise: 0.0, gyro_bias: [0.1, 0.0, -0.2]}}\n")
        self.assertGreater(np.abs(truth).max(), 1e-4)  # the body does turn: the comparison means something
        np.testing.assert_allclose(measured, truth + [0.1, 0.0, -0.2], rtol=0.0, atol=1e-12)

    def test_default_gyro_is_noisy(self):
        truth, measured = gyro_and_imu(SCENARIO)
        error = measured - truth
        # 0.002 rad/s std per axis: three draws all below 1e-5 have probability ~1e-7.
        self.assertGreater(np.abs(error).max(), 1e-5)
        self.assertLess(np.abs(error).max(), 5 * SensorsConfig().imu.gyro_noise)


class JointEncoderTest(unittest.TestCase):
    def test_position_noise_and_quantisation(self):
        x = np.linspace(-1.0, 1.0, 12)
        cfg = JointEncoderNoise(position_noise=0.0, velocity_noise=0.0, position_resolution=0.01)
        enc = JointEncoders(0.002, np.arange(12), np.arange(12), 12, 0, cfg)
        simulator = Simulator(enc)
        enc.GetInputPort("plant_state").FixValue(simulator.get_mutable_context(), x)
        simulator.Initialize()
        q = enc.GetOutputPort("leg_joint_position").Eval(simulator.get_context())
        np.testing.assert_allclose(q / 0.01, np.round(q / 0.01), atol=1e-9)  # whole counts
        self.assertTrue(np.all((x - 0.01 < q + 1e-12) & (q <= x + 1e-12)))

        noisy = JointEncoders(0.002, np.arange(12), np.arange(12), 12, 0, JointEncoderNoise(position_noise=0.001))
        simulator = Simulator(noisy)
        noisy.GetInputPort("plant_state").FixValue(simulator.get_mutable_context(), x)
        simulator.Initialize()
        error = noisy.GetOutputPort("leg_joint_position").Eval(simulator.get_context()) - x
        self.assertTrue(0.0 < np.abs(error).max() < 0.005)


class EncoderKernelTest(unittest.TestCase):
    def test_joint_encoder_kernel_reads_whole_counts_below_the_noisy_angle(self):
        rng = np.random.default_rng(8)
        x, qi, vi = rng.normal(size=40), rng.permutation(40)[:12], rng.permutation(40)[:12]
        q_noise, v_noise = rng.normal(size=(5, 12)) * 1e-3, rng.normal(size=(5, 12)) * 1e-2
        q, v = np.empty(12), np.empty(12)
        joint_encoder_sample(x, qi, vi, q_noise, v_noise, 3, 0.01, q, v)
        noisy = x[qi] + q_noise[3]  # the angle the encoder sees, with row 3 of the noise table
        np.testing.assert_allclose(q / 0.01, np.round(q / 0.01), rtol=0.0, atol=1e-9)  # whole counts
        self.assertTrue(np.all((q <= noisy + 1e-12) & (noisy < q + 0.01 + 1e-12)))  # the count below
        np.testing.assert_array_equal(v, x[vi] + v_noise[3])  # velocity: true + white noise, unquantised
        joint_encoder_sample(x, qi, vi, np.zeros((0, 12)), v_noise, 3, 0.0, q, v)  # no noise, no quantisation
        np.testing.assert_array_equal(q, x[qi])

    def test_wheel_encoder_kernel_counts_and_its_pll_follows_a_steady_wheel(self):
        """Hall counts below the true angle; the PLL (bandwidth 100 rad/s) locks onto a wheel
        turning at 20 rad/s: after 0.5 s its mean velocity is the wheel's within 1 %, its
        position within a count, though one count is 37 rad/s of velocity at 500 Hz."""
        qi, count, dt, rate = np.array([3, 7, 11, 15]), 2 * np.pi / 84, 0.002, np.array([20.0, -20.0, 5.0, 0.0])
        x = np.zeros(16)
        pll, out, q, v = np.zeros(8), np.empty(8), np.empty(4), np.empty(4)
        vel = []
        for k in range(250):
            x[qi] = 0.3 + rate * k * dt
            wheel_encoder_sample(x, qi, count, pll, 100.0, dt, out, q, v)
            np.testing.assert_allclose(q / count, np.round(q / count), rtol=0.0, atol=1e-9)
            self.assertTrue(np.all((q <= x[qi] + 1e-12) & (x[qi] < q + count + 1e-12)))
            np.testing.assert_array_equal(v, out[4:])  # the velocity output is the PLL's
            pll = out.copy()
            vel.append(v.copy())
        np.testing.assert_allclose(np.mean(vel[-50:], axis=0), rate, rtol=0.01, atol=0.05)
        self.assertLess(np.abs(pll[:4] - x[qi]).max(), count)
        enc = WheelEncoders(dt, qi, 16, 84, 100.0)
        np.testing.assert_array_equal(enc.quantise(x[qi]), q)


class PllStabilityTest(unittest.TestCase):
    def test_bandwidth_too_high_for_the_rate(self):
        robot = RobotModel.load("wheeled_mini_cheetah")
        builder = DiagramBuilder()
        plant, _, _ = add_plant(builder, PlantConfig(), robot)
        plant.Finalize()
        cfg = SensorsConfig(wheel_encoders=WheelEncoderFilter(pll_bandwidth=500.0))
        with self.assertRaises(ConfigError) as ctx:
            add_sensors(builder, plant, robot, 0.002, 0, cfg)  # 500 rad/s x 2 ms = 1: diverges
        self.assertEqual(ctx.exception.key, "sensors.wheel_encoders.pll_bandwidth")


if __name__ == "__main__":
    unittest.main()
