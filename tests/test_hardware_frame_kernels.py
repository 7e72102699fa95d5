"""The compiled frame work (hardware/protocols/frame_kernels.py) against its independent references: the
hand-packed Mini Cheetah protocol (mini_cheetah_motor.py) and cantools' own encode/decode of the
DBC, bit for bit; Drives' batched paths against its per-frame ones; the emulated drives' torque and
timeouts by worked values."""

from __future__ import annotations

import unittest

import numpy as np

from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config
from hybrid_drake.hardware.protocols import frame_kernels as fk
from hybrid_drake.hardware.protocols import mini_cheetah_motor as mc
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.robot.drives import TWO_PI, AxisStatus, Drives, JointReading
from hybrid_drake.hardware.virtual.drive_kernels import any_stale, drive_torque

R = mc.MotorRanges()
ROW = np.array([[R.p_min, R.p_max, R.v_min, R.v_max, R.kp_min, R.kp_max, R.kd_min, R.kd_max, R.t_min, R.t_max]])
CFG = load_hardware_config(bundled_config_path())


def spans(n: int, rng) -> np.ndarray:
    """Values across and beyond each command field's range (clamping exercised), edges included."""
    lo, hi = ROW[0, 0::2], ROW[0, 1::2]
    x = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (n, 5))
    x[:5] = np.array([lo, hi, lo, hi, hi])  # edges; every field at its maximum (the special frames' bytes)
    return x


class MiniCheetahKernelTest(unittest.TestCase):
    def test_command_frames_match_the_hand_packed_protocol(self):
        x = spans(400, np.random.default_rng(1))
        out = np.zeros((len(x), 8), np.uint8)
        clamped = fk.mc_pack_commands(x, np.repeat(ROW, len(x), 0), out)
        total = 0
        for k, row in enumerate(x):
            data, c = mc.pack_command(mc.MotorCommand(row[0], row[1], row[2], row[3], row[4]), R)
            self.assertEqual(bytes(out[k]), data, row)
            total += c
        self.assertEqual(clamped, total)
        back = np.zeros((len(x), 5))
        fk.mc_unpack_commands(out, np.repeat(ROW, len(x), 0), back)
        for k in range(len(x)):
            ref = mc.unpack_command(bytes(out[k]), R)
            np.testing.assert_array_equal(back[k], [ref.position, ref.velocity, ref.kp, ref.kd, ref.torque_ff])

    def test_reply_frames_match_the_hand_packed_protocol(self):
        rng = np.random.default_rng(2)
        x = spans(300, rng)[:, [0, 1, 4]]
        ids = rng.integers(0, 256, len(x)).astype(float)
        out = np.zeros((len(x), 6), np.uint8)
        clamped = fk.mc_pack_replies(ids, x, np.repeat(ROW, len(x), 0), out)
        total = 0
        for k, (p, v, t) in enumerate(x):
            data, c = mc.pack_reply(mc.MotorReply(int(ids[k]), p, v, t), R)
            self.assertEqual(bytes(out[k]), data)
            total += c
        self.assertEqual(clamped, total)
        back = np.zeros((len(x), 3))
        fk.mc_unpack_replies(out, np.repeat(ROW, len(x), 0), back)
        for k in range(len(x)):
            ref = mc.unpack_reply(bytes(out[k]), R)
            np.testing.assert_array_equal(back[k], [ref.position, ref.velocity, ref.torque])

    def test_a_non_finite_field_packs_nothing(self):
        x = np.zeros((2, 5))
        x[1, 3] = np.nan
        self.assertEqual(fk.mc_pack_commands(x, np.repeat(ROW, 2, 0), np.zeros((2, 8), np.uint8)), -1)


class SignalTableTest(unittest.TestCase):
    def test_packing_and_unpacking_match_cantools(self):
        rng = np.random.default_rng(3)
        db = odrive.database()
        for cmd in (odrive.Cmd.SET_INPUT_VEL, odrive.Cmd.GET_ENCODER_ESTIMATES, odrive.Cmd.HEARTBEAT,
                    odrive.Cmd.SET_VEL_GAINS, odrive.Cmd.SET_AXIS_STATE, odrive.Cmd.SET_INPUT_TORQUE):
            table = odrive.SignalTable(cmd)
            msg = db.get_message_by_frame_id(int(cmd))
            for _ in range(200):
                values = {}
                for s in msg.signals:
                    if s.is_float:
                        values[s.name] = float(rng.normal(0.0, 10.0) * 10.0 ** rng.integers(-3, 4))
                    else:
                        values[s.name] = int(rng.integers(0, 2 ** s.length))
                vec = np.array([values[s.name] for s in msg.signals], float)
                out = np.zeros(table.length, np.uint8)
                self.assertTrue(fk.le_pack(table.table, vec, out))
                ref = bytes(msg.encode(values, strict=True))
                self.assertEqual(bytes(out), ref, (msg.name, values))
                got = np.zeros(len(vec))
                self.assertTrue(fk.le_unpack(table.table, out, got))
                dec = msg.decode(ref, decode_choices=False)
                np.testing.assert_array_equal(got, [float(dec[s.name]) for s in msg.signals])

    def test_rows_pack_as_each_row_alone(self):
        table = odrive.SignalTable(odrive.Cmd.GET_ENCODER_ESTIMATES)
        values = np.random.default_rng(5).normal(0.0, 50.0, (4, 2))
        rows = np.zeros((4, 8), np.uint8)
        self.assertTrue(fk.le_pack_rows(table.table, values, rows))
        for k in range(4):
            one = np.zeros(8, np.uint8)
            fk.le_pack(table.table, values[k], one)
            self.assertEqual(bytes(rows[k]), bytes(one))
        values[2, 1] = np.nan
        self.assertFalse(fk.le_pack_rows(table.table, values, rows))

    def test_a_non_finite_float_is_refused_both_ways(self):
        table = odrive.SignalTable(odrive.Cmd.GET_ENCODER_ESTIMATES)
        self.assertFalse(fk.le_pack(table.table, np.array([np.inf, 0.0]), np.zeros(8, np.uint8)))
        nan = np.frombuffer(np.array([np.nan, 1.0], "<f4").tobytes(), np.uint8).copy()
        self.assertFalse(fk.le_unpack(table.table, nan, np.zeros(2)))


class DrivesBatchTest(unittest.TestCase):
    def test_batched_decode_agrees_with_per_frame_decode(self):
        drives = Drives(CFG)
        rng = np.random.default_rng(4)
        per_bus: dict[str, list] = {}
        for i, j in enumerate(drives.joints):
            if j.driver == "mini_cheetah":
                data, _ = mc.pack_reply(mc.MotorReply(j.id, rng.uniform(-3, 3), rng.uniform(-9, 9), 1.0),
                                        drives.ranges[i])
                per_bus.setdefault(j.bus, []).append((CFG.host_id, data, False, False))
            else:
                per_bus.setdefault(j.bus, []).append((*odrive.encoder_estimates(j.id, 0.3 * i, -1.5), False, False))
                per_bus[j.bus].append((*odrive.heartbeat(j.id, 0x800, odrive.AxisState.IDLE), False, False))
        per_bus[drives.joints[0].bus] += [(CFG.host_id, b"\x01\x02", False, False),  # short reply
                                          (0x7FF, b"", False, False),  # unknown id
                                          (1, bytes(8), False, True)]  # an extended / error frame
        for bus, frames in per_bus.items():
            joints, q, v, statuses, malformed = drives.decode_batch(bus, frames)
            want, want_status, want_bad = {}, [], 0
            for arb, data, remote, bad in frames:
                try:
                    if bad:
                        raise odrive.MalformedFrame("bad")
                    r = drives.decode(bus, arb, data, remote)
                except odrive.MalformedFrame:
                    want_bad += 1
                    continue
                if isinstance(r, JointReading):
                    want[r.joint] = (r.position, r.velocity)
                elif isinstance(r, AxisStatus):
                    want_status.append(r)
            self.assertEqual(malformed, want_bad, bus)
            self.assertEqual(statuses, want_status)
            self.assertEqual(sorted(joints), sorted(want))
            for i, qi, vi in zip(joints, q, v, strict=True):
                self.assertAlmostEqual(qi, want[i][0], places=12)
                self.assertAlmostEqual(vi, want[i][1], places=12)
        # A tick's batches of every bus at once: the same as bus by bus.
        each = [drives.decode_batch(bus, frames) for bus, frames in per_bus.items()]
        joints, q, v, statuses, malformed = drives.decode_all(list(per_bus.items()))
        self.assertEqual(malformed, sum(e[4] for e in each))
        self.assertEqual(statuses, [a for e in each for a in e[3]])
        self.assertEqual(dict(zip(joints, zip(q, v, strict=True), strict=True)),
                         {i: (qi, vi) for e in each for i, qi, vi in zip(e[0], e[1], e[2], strict=True)})

    def test_command_frames_are_the_protocol_modules_frames(self):
        lim_v, lim_t = np.full(16, 30.0), np.full(16, 20.0)
        drives = Drives(CFG, lim_v, lim_t)
        rng = np.random.default_rng(5)
        q, v, tau = rng.uniform(-1, 1, 16), rng.uniform(-40, 40, 16), rng.uniform(-25, 25, 16)
        kp, kd = rng.uniform(0, 50, 16), rng.uniform(0, 2, 16)
        frames, clamped = drives.command_frames(q, v, tau, kp, kd)
        total = 0
        for i, j in enumerate(drives.joints):
            p_m, v_m, t_m, kp_m, kd_m = drives.to_motor(i, q[i], v[i], tau[i], kp[i], kd[i])
            if j.driver == "mini_cheetah":
                data, c = mc.pack_command(mc.MotorCommand(p_m, v_m, kp_m, kd_m, t_m), drives.ranges[i])
                self.assertEqual(frames[i], (j.bus, j.id, data))
            else:
                arb, data, c = odrive.set_input_vel(j.id, v_m / TWO_PI, t_m, drives.axis_limits[i])
                self.assertEqual(frames[i], (j.bus, arb, data))
            total += c
        self.assertEqual(clamped, total)
        self.assertGreater(total, 0)  # the limits above are exceeded on purpose
        v[3] = np.nan
        with self.assertRaises(ValueError):
            drives.command_frames(q, v, tau, kp, kd)


class EmulatedDriveKernelTest(unittest.TestCase):
    """The emulated drives' compiled per-step checks: worked values and their bounds."""

    def test_torque_is_the_saturated_pd_of_each_drive(self):
        q, v = np.array([0.1, 0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0])
        q_d, v_d = np.array([0.3, 0.0, 5.0, 0.0]), np.array([0.0, 3.0, 0.0, 0.0])
        tau_ff, kp = np.array([0.5, 0.0, 0.0, 9.0]), np.array([10.0, 0.0, 10.0, 0.0])
        kd = np.array([1.0, 99.0, 0.0, 0.0])
        wheel_kd, effort = np.array([0.0, 0.25, 0.0, 0.0]), np.array([20.0, 20.0, 20.0, 20.0])
        active, wheel = np.array([True, True, True, False]), np.array([False, True, False, False])
        out = np.full(4, np.nan)
        drive_torque(q, v, active, wheel, q_d, v_d, tau_ff, kp, kd, wheel_kd, effort, out)
        # 10 x 0.2 + 1 x 0 + 0.5; a wheel: its velocity gain 0.25 x 2, not kd; 10 x 5 saturated at 20; inactive.
        np.testing.assert_allclose(out, [2.5, 0.5, 20.0, 0.0], rtol=1e-15, atol=0.0)
        q_d[0] = np.nan  # a NaN set-point is not clamped into a torque (the frames never carry one)
        drive_torque(q, v, active, wheel, q_d, v_d, tau_ff, kp, kd, wheel_kd, effort, out)
        self.assertTrue(np.isnan(out[0]))
        rng = np.random.default_rng(3)
        for _ in range(200):
            args = [10.0 * rng.normal(size=16) for _ in range(8)]
            active, wheel = rng.random(16) < 0.7, rng.random(16) < 0.25
            effort = 20.0 * np.abs(rng.normal(size=16))
            out = np.empty(16)
            drive_torque(*args[:2], active, wheel, *args[2:], effort, out)
            self.assertTrue(np.all(np.abs(out) <= effort))
            self.assertTrue(np.all(out[~active] == 0.0))

    def test_stale_is_any_active_drive_unheard_for_longer_than_the_timeout(self):
        t, shortest = 1.0, 0.05
        last_rx, active = np.full(16, t - 0.01), np.ones(16, bool)
        self.assertFalse(any_stale(t, last_rx, active, shortest))
        last_rx[5] = t - shortest * (1 - 1e-9)
        self.assertFalse(any_stale(t, last_rx, active, shortest))
        last_rx[5] = t - shortest * (1 + 1e-9)
        self.assertTrue(any_stale(t, last_rx, active, shortest))
        active[5] = False  # an inactive drive is not waited for
        self.assertFalse(any_stale(t, last_rx, active, shortest))
        last_rx[9] = -np.inf  # never heard
        self.assertTrue(any_stale(t, last_rx, active, shortest))
        self.assertFalse(any_stale(t, last_rx, active, np.inf))  # no timeout


if __name__ == "__main__":
    unittest.main()
