"""Protocols of the robot side: Mini Cheetah motor frames, ODrive CANSimple, MIP IMU packets,
the hardware config and the pure safety logic. No Drake simulation, no bus."""

from __future__ import annotations

import math
import struct
import unittest
from pathlib import Path

import numpy as np

from hybrid_drake.config.controller_config import JointGains, load_controller_config
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config
from hybrid_drake.hardware.protocols import mini_cheetah_motor as mc
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.protocols.errors import MalformedFrame
from hybrid_drake.hardware.protocols.imu import ImuSample, MicrostrainMipImu, MipParser, mip_packet, sample_packet
from hybrid_drake.hardware.robot import safety
from hybrid_drake.hardware.robot.drives import AxisStatus, Drives, JointReading
from hybrid_drake.model.robot_model import RobotModel

R = mc.MotorRanges()


class MiniCheetahMotorTest(unittest.TestCase):
    def test_known_command_vectors(self):
        zero, c = mc.pack_command(mc.MotorCommand(0.0, 0.0, 0.0, 0.0, 0.0), R)
        self.assertEqual(zero.hex(), "7fff7ff0000007ff")
        self.assertEqual(c, 0)
        top, c = mc.pack_command(mc.MotorCommand(12.5, 65.0, 500.0, 5.0, 17.0), R)
        # p = 0xFFFF, v = 0xFFF, kp = 0xFFF, kd = 0xFFF, t = int(35 * 4095 / 36) = 3981 = 0xF8D
        self.assertEqual(top.hex(), "ffffffffffffff8d")
        low, _ = mc.pack_command(mc.MotorCommand(-12.5, -65.0, 0.0, 0.0, -18.0), R)
        self.assertEqual(low, bytes(8))
        # kp 250 -> 2047 = 0x7FF, kd 2.5 -> 0x7FF: nibbles straddle bytes 3/4 and 6/7
        mid, _ = mc.pack_command(mc.MotorCommand(0.0, 0.0, 250.0, 2.5, 0.0), R)
        self.assertEqual(mid.hex(), "7fff7ff7ff7ff7ff")

    def test_known_reply_vector(self):
        r = mc.unpack_reply(bytes.fromhex("037fff7ff7ff"), R)
        self.assertEqual(r.motor_id, 3)
        self.assertAlmostEqual(r.position, 0.0, delta=2e-4)
        self.assertAlmostEqual(r.velocity, 0.0, delta=0.02)
        self.assertAlmostEqual(r.torque, 0.0, delta=0.005)
        data, _ = mc.pack_reply(mc.MotorReply(3, 0.0, 0.0, 0.0), R)
        self.assertEqual(data.hex(), "037fff7ff7ff")

    def test_round_trip_within_one_lsb(self):
        rng = np.random.default_rng(0)
        lsb = mc.resolution(R)
        for _ in range(200):
            cmd = mc.MotorCommand(rng.uniform(-12.5, 12.5), rng.uniform(-65, 65), rng.uniform(0, 500),
                                  rng.uniform(0, 5), rng.uniform(-18, 18))
            data, clamped = mc.pack_command(cmd, R)
            self.assertEqual(clamped, 0)
            back = mc.unpack_command(data, R)
            for f in ("position", "velocity", "kp", "kd", "torque_ff"):
                self.assertLessEqual(abs(getattr(back, f) - getattr(cmd, f)), getattr(lsb, f) + 1e-9, f)
            reply = mc.MotorReply(7, cmd.position, cmd.velocity, cmd.torque_ff)
            got = mc.unpack_reply(mc.pack_reply(reply, R)[0], R)
            self.assertEqual(got.motor_id, 7)
            self.assertLessEqual(abs(got.position - reply.position), lsb.position + 1e-9)

    def test_custom_ranges(self):
        r = mc.MotorRanges(p_min=-4.0, p_max=4.0, t_min=-10.0, t_max=10.0)
        data, c = mc.pack_command(mc.MotorCommand(4.0, 0.0, 0.0, 0.0, 10.0), r)
        self.assertEqual(c, 0)
        self.assertEqual(data[:2], b"\xff\xff")
        self.assertAlmostEqual(mc.unpack_command(data, r).torque_ff, 10.0)

    def test_out_of_range_clamped_and_counted(self):
        data, c = mc.pack_command(mc.MotorCommand(20.0, -100.0, 600.0, -1.0, -30.0), R)
        self.assertEqual(c, 5)
        back = mc.unpack_command(data, R)
        self.assertAlmostEqual(back.position, 12.5)
        self.assertAlmostEqual(back.velocity, -65.0)
        self.assertAlmostEqual(back.kp, 500.0)
        self.assertAlmostEqual(back.kd, 0.0)
        self.assertAlmostEqual(back.torque_ff, -18.0)
        _, c = mc.pack_reply(mc.MotorReply(1, 13.0, 0.0, 0.0), R)
        self.assertEqual(c, 1)

    def test_non_finite_never_packed(self):
        # A NaN once became the bottom of its range: -12.5 rad, or -18 N m of torque.
        for bad in (float("nan"), float("inf"), float("-inf")):
            for k in range(5):
                fields = [0.0, 0.0, 10.0, 1.0, 0.0]
                fields[k] = bad
                with self.assertRaises(ValueError):
                    mc.pack_command(mc.MotorCommand(*fields), R)

    def test_never_packs_a_special_frame(self):
        # Every field at the top would read as "enter motor mode" etc.: backed off, counted.
        for t in (17.96, 17.97, 17.99, 18.0):
            data, c = mc.pack_command(mc.MotorCommand(12.5, 65.0, 500.0, 5.0, t), R)
            self.assertEqual(mc.classify_command(data), mc.FrameKind.COMMAND)

    def test_special_frames(self):
        self.assertEqual(mc.ENTER_MOTOR_MODE.hex(), "fffffffffffffffc")
        self.assertEqual(mc.EXIT_MOTOR_MODE.hex(), "fffffffffffffffd")
        self.assertEqual(mc.SET_ZERO.hex(), "fffffffffffffffe")
        self.assertIs(mc.classify_command(mc.ENTER_MOTOR_MODE), mc.FrameKind.ENTER_MOTOR_MODE)
        self.assertIs(mc.classify_command(mc.EXIT_MOTOR_MODE), mc.FrameKind.EXIT_MOTOR_MODE)
        self.assertIs(mc.classify_command(mc.SET_ZERO), mc.FrameKind.SET_ZERO)

    def test_malformed_rejected(self):
        for bad in (b"", b"\x01\x02", bytes(7), bytes(9)):
            with self.assertRaises(MalformedFrame):
                mc.unpack_reply(bad, R)
            with self.assertRaises(MalformedFrame):
                mc.classify_command(bad)
        with self.assertRaises(MalformedFrame):
            mc.unpack_command(mc.EXIT_MOTOR_MODE, R)


class OdriveTest(unittest.TestCase):
    def test_known_vectors(self):
        arb, data, c = odrive.set_input_vel(4, 1.0, 0.0, odrive.AxisLimits(10.0, 2.0))
        self.assertEqual((arb, data.hex(), c), (0x08D, "0000803f00000000", 0))
        arb, data, _ = odrive.set_input_torque(1, -2.0, odrive.AxisLimits(10.0, 5.0))
        self.assertEqual((arb, data.hex()), (0x02E, "000000c0"))
        arb, data = odrive.set_axis_state(3, odrive.AxisState.CLOSED_LOOP_CONTROL)
        self.assertEqual((arb, data.hex()), (0x067, "08000000"))
        arb, data = odrive.set_controller_mode(0, odrive.ControlMode.VELOCITY, odrive.InputMode.PASSTHROUGH)
        self.assertEqual((arb, data.hex()), (0x00B, "0200000001000000"))
        self.assertEqual(odrive.estop(2), (0x042, b""))
        self.assertEqual(odrive.clear_errors(2), (0x058, b""))
        arb, data = odrive.heartbeat(4, 0, odrive.AxisState.CLOSED_LOOP_CONTROL)
        self.assertEqual((arb, data.hex()), (0x081, "0000000008000000"))
        arb, data = odrive.encoder_estimates(4, 0.5, -2.0)
        self.assertEqual((arb, data.hex()), (0x089, "0000003f000000c0"))

    def test_decode_round_trip(self):
        f = odrive.decode(*odrive.encoder_estimates(5, 1.25, -3.5))
        self.assertEqual((f.node_id, f.cmd), (5, odrive.Cmd.GET_ENCODER_ESTIMATES))
        self.assertEqual(f.signals, {"Pos_Estimate": 1.25, "Vel_Estimate": -3.5})
        f = odrive.decode(0x081, bytes.fromhex("4000000001000000"))
        self.assertEqual(f.signals["Axis_Error"], 0x40)
        self.assertEqual(f.signals["Axis_State"], odrive.AxisState.IDLE)
        f = odrive.decode(*odrive.set_input_vel(4, 2.5, -0.5, odrive.AxisLimits(10, 2))[:2])
        self.assertEqual(f.signals, {"Input_Vel": 2.5, "Input_Torque_FF": -0.5})
        self.assertTrue(odrive.decode(0x089, b"", remote=True).remote)

    def test_clamped_and_counted(self):
        lim = odrive.AxisLimits(vel_limit=30.0, torque_limit=2.1)
        arb, data, c = odrive.set_input_vel(4, 100.0, -5.0, lim)
        self.assertEqual(c, 2)
        self.assertEqual(struct.unpack("<2f", data), (30.0, np.float32(-2.1)))
        for bad in (float("nan"), float("inf"), float("-inf")):
            with self.assertRaises(ValueError):  # NaN once became a 0 set-point, inf the limit
                odrive.set_input_vel(4, bad, 0.0, lim)
            with self.assertRaises(ValueError):
                odrive.set_input_vel(4, 0.0, bad, lim)
            with self.assertRaises(ValueError):
                odrive.set_input_torque(4, bad, lim)
            with self.assertRaises(ValueError):
                odrive.set_vel_gains(4, bad, 0.0)

    def test_malformed_rejected(self):
        with self.assertRaises(MalformedFrame):
            odrive.decode(0x089, bytes(4))  # wrong length
        with self.assertRaises(MalformedFrame):
            odrive.decode(0x08F, bytes(8))  # unknown command 0x0F
        with self.assertRaises(MalformedFrame):
            odrive.decode(0x089, struct.pack("<2f", float("nan"), 0.0))  # garbage content
        with self.assertRaises(MalformedFrame):
            odrive.decode(0x1234, bytes(8))  # not an 11-bit id


class MipImuTest(unittest.TestCase):
    def test_packet_round_trip_and_garbage(self):
        s = ImuSample(np.array([0.9, 0.1, -0.2, 0.3]), np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.5, 9.8]))
        good = sample_packet(s)
        self.assertEqual(good[:2], b"\x75\x65")
        corrupt = bytearray(good)
        corrupt[10] ^= 0xFF
        stream = _Chunks([b"\x00\x75garbage", bytes(corrupt), good[:7], good[7:]])
        imu = MicrostrainMipImu(stream)
        got = None
        for _ in range(4):
            got = imu.poll() or got
        np.testing.assert_allclose(got.orientation, s.orientation, atol=1e-6)
        np.testing.assert_allclose(got.angular_velocity, s.angular_velocity, atol=1e-6)
        np.testing.assert_allclose(got.linear_acceleration, s.linear_acceleration, atol=1e-5)
        self.assertGreaterEqual(imu.rejected, 1)

    def test_checksum_known_vector(self):
        # The MIP "ping" command (set 0x01, field 0x01) is 75 65 01 02 02 01 E0 C6.
        self.assertEqual(mip_packet(0x01, [(0x01, b"")]).hex(), "756501020201e0c6")
        self.assertEqual(mip_packet(0x80, []).hex(), "756580005a03")
        self.assertEqual(MipParser().feed(mip_packet(0x80, [])), [(0x80, {})])


class _Chunks:
    def __init__(self, chunks):
        self._chunks = list(chunks)

    def read(self, n):
        return self._chunks.pop(0) if self._chunks else b""


class ConfigTest(unittest.TestCase):
    def setUp(self):
        self.path = bundled_config_path()
        self.cfg = load_hardware_config(self.path)
        self.robot = RobotModel.load(self.cfg.robot)

    def test_bundled_config_loads_and_fits_the_drives(self):
        lim = safety.JointLimits.from_config(self.cfg, self.robot)
        drives = Drives(self.cfg)
        kd_max = np.maximum(lim.kd, lim.damping_kd)
        self.assertEqual(drives.check_ranges(lim.q_lower, lim.q_upper, lim.v_max, lim.tau_max, lim.kp, kd_max), [])

    def test_gains_are_the_controller_configs(self):
        gains = load_controller_config(self.robot.name).gains
        lim = safety.JointLimits.from_config(self.cfg, self.robot)
        for i, name in enumerate(self.robot.joint_names):
            part = ("abad", "hip", "knee", "wheel").index(name.split("_")[1])
            want = (0.0, gains.kd_wheel) if part == 3 else (gains.kp_leg[part], gains.kd_leg[part])
            self.assertEqual((lim.kp[i], lim.kd[i]), want, name)
        other = JointGains(kp_leg=[40.0, 50.0, 70.0], kd_leg=[1.0, 1.2, 2.0], kd_wheel=0.3)
        lim = safety.JointLimits.from_config(self.cfg, self.robot, gains=other)
        np.testing.assert_array_equal(lim.kp[:4], [40.0, 50.0, 70.0, 0.0])
        np.testing.assert_array_equal(lim.kd[:4], [1.0, 1.2, 2.0, 0.3])

    def test_joint_gains_are_not_hardware_keys(self):
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            text = self.path.read_text().replace("id: 1, direction: -1}", "id: 1, direction: -1, kp: 60.0}", 1)
            (Path(d) / "bad.yaml").write_text(text)
            with self.assertRaises(ConfigError) as ctx:
                load_hardware_config(Path(d) / "bad.yaml")
            self.assertEqual(ctx.exception.key, "joints[0].kp")
            self.assertIn("unknown key", str(ctx.exception))

    def _bad(self, tmp: Path, patch: str, key: str):
        text = self.path.read_text() + patch
        p = tmp / "bad.yaml"
        p.write_text(text)
        with self.assertRaises(ConfigError) as ctx:
            load_hardware_config(p)
        self.assertIn(key, str(ctx.exception))
        self.assertIn("bad.yaml", str(ctx.exception))

    def test_strict_errors_name_file_and_key(self):
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            self._bad(tmp, "bogus: 1\n", "bogus")
            self._bad(tmp, "loop_rate_hz: fast\n", "loop_rate_hz")
            text = self.path.read_text().replace("id: 3, direction: -1", "id: 2, direction: -1", 1)
            (tmp / "bad.yaml").write_text(text)
            with self.assertRaises(ConfigError) as ctx:
                load_hardware_config(tmp / "bad.yaml")
            self.assertIn("joints[2].id", str(ctx.exception))
            text = self.path.read_text().replace("t: [-18.0, 18.0]", "t: [-10.0, 10.0]", 1)
            (tmp / "bad.yaml").write_text(text)
            with self.assertRaises(ConfigError) as ctx:
                load_hardware_config(tmp / "bad.yaml")
            self.assertIn("motor_ranges", str(ctx.exception))  # knee 27 N m / 1.555 > 10
            text = self.path.read_text().replace("direction: -1", "direction: 2", 1)
            (tmp / "bad.yaml").write_text(text)
            with self.assertRaises(ConfigError) as ctx:
                load_hardware_config(tmp / "bad.yaml")
            self.assertIn("direction", str(ctx.exception))

    def test_limits_may_only_tighten(self):
        self.cfg.joints[2].torque_limit = 100.0
        with self.assertRaises(ConfigError):
            safety.JointLimits.from_config(self.cfg, self.robot)
        self.cfg.joints[2].torque_limit = 10.0
        lim = safety.JointLimits.from_config(self.cfg, self.robot)
        self.assertEqual(lim.tau_max[2], 10.0)
        self.assertEqual(lim.tau_max[0], self.robot.effort_limits[0])

    def test_drive_conversions_and_decode(self):
        self.cfg.joints[2].zero_offset = 0.3
        drives = Drives(self.cfg)
        frames, c = drives.command_frames(np.full(16, 1.0), np.full(16, 2.0), np.full(16, 3.0),
                                          np.full(16, 60.0), np.full(16, 1.5))
        self.assertEqual(c, 0)
        bus, arb, data = frames[2]  # FR_knee: direction -1, gear 1.555, zero 0.3
        self.assertEqual((bus, arb), ("can0", 3))
        m = mc.unpack_command(data, R)
        self.assertAlmostEqual(m.position, -1.555 * 0.7, delta=1e-3)
        self.assertAlmostEqual(m.velocity, -1.555 * 2.0, delta=0.05)
        self.assertAlmostEqual(m.torque_ff, -3.0 / 1.555, delta=0.01)
        self.assertAlmostEqual(m.kp, 60.0 / 1.555**2, delta=0.2)
        reply, _ = mc.pack_reply(mc.MotorReply(3, m.position, m.velocity, m.torque_ff), R)
        got = drives.decode("can0", 0, reply)
        self.assertIsInstance(got, JointReading)
        self.assertEqual(got.joint, 2)
        self.assertAlmostEqual(got.position, 1.0, delta=1e-3)
        self.assertAlmostEqual(got.torque, 3.0, delta=0.02)
        bus, arb, data = frames[3]  # FR_wheel, ODrive node 4, direction -1
        self.assertEqual(arb, 0x08D)
        self.assertAlmostEqual(struct.unpack("<2f", data)[0], -2.0 / (2 * math.pi), places=6)
        est = drives.decode("can1", *odrive.encoder_estimates(4, 0.25, 1.0))
        self.assertEqual(est.joint, 7)
        self.assertAlmostEqual(est.position, math.pi / 2)
        hb = drives.decode("can0", *odrive.heartbeat(4, 0, odrive.AxisState.IDLE))
        self.assertEqual(hb, AxisStatus(3, 0, 1))
        for bus, arb, data in (("can0", 0, bytes.fromhex("097fff7ff7ff")), ("can0", 0, b"\x01\x02"),
                               ("can0", 0x555, bytes(8)), ("can0", 0x089, bytes(3))):
            with self.assertRaises(MalformedFrame):
                drives.decode(bus, arb, data)


class SafetyTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cfg = load_hardware_config(bundled_config_path())
        cls.lim = safety.JointLimits.from_config(cfg, RobotModel.load(cfg.robot))

    def test_deadlines(self):  # the limits, the watchdog and the measured limits: test_hardware_safety_kernels
        # (missed slots, streak): late beyond the slack, at least one slot; floor(lateness/period) of them.
        self.assertEqual(safety.deadline_step(0.0015, 0.002, 0.5, 3), (1, 4))
        self.assertEqual(safety.deadline_step(0.0071, 0.002, 1.0, 1), (3, 4))
        # On time: no slot missed, the streak left to the tick's end (an overrun keeps it going).
        self.assertEqual(safety.deadline_step(0.0005, 0.002, 0.5, 4), (0, 4))
        self.assertEqual(safety.deadline_step(float("nan"), 0.002, 1.0, 2), (0, 2))
        # The schedule drops whole periods only: less than one late, it stands.
        self.assertEqual([safety.skipped_periods(x, 0.002) for x in (0.0015, 0.0021, 0.0071)], [0, 1, 3])

    def test_damping(self):
        q, v, tau, kp, kd = safety.damping_command(self.lim, np.full(16, 0.5))
        self.assertTrue(np.all(kp == 0.0) and np.all(tau == 0.0) and np.all(v == 0.0))
        self.assertTrue(np.all(kd > 0.0))


if __name__ == "__main__":
    unittest.main()
