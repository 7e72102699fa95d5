"""`--bus virtual`: the simulated robot in its own process, over CAN links that cross processes.

These runs are in real time (the robot keeps its own clock), so their timeouts are widened: a
loaded test machine must not trip the watchdog before the event under test does.
"""

from __future__ import annotations

import dataclasses
import time
import unittest

import can
import pytest
from can.interfaces.udp_multicast.utils import pack_message
from machine_speed import skip_if_tick_over

from hybrid_drake.diagrams.hardware import run_session
from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config
from hybrid_drake.hardware.virtual.virtual_link import (
    _PACKER,
    MAX_DATAGRAM,
    LinkSpec,
    _message_map,
    datagrams,
    new_link_spec,
    open_side,
)

# Measures this machine's timing: scripts/test.sh runs it alone (pyproject's `quiet` marker).
pytestmark = pytest.mark.quiet

CFG = load_hardware_config(bundled_config_path())


def patient(cfg=CFG, **safety):
    """Deadlines and timeouts far beyond what a loaded machine's hiccups reach."""
    wide = {"max_missed_deadlines": 1000, "motor_timeout": 0.2, "imu_timeout": 0.2, "odrive_watchdog_timeout": 0.5,
            "mini_cheetah_can_timeout": 0.5}
    s = dataclasses.replace(cfg.safety, **{**wide, **safety})
    return dataclasses.replace(cfg, safety=s)


def drain(bus, wait: float = 0.5) -> list[can.Message]:
    out, end = [], time.monotonic() + wait
    while time.monotonic() < end:
        msg = bus.recv(0.01)
        if msg is not None:
            out.append(msg)
    return out


class LinkTest(unittest.TestCase):
    def test_each_side_hears_the_other_and_never_itself(self):
        spec = new_link_spec(CFG.virtual, list(CFG.buses))
        self.assertEqual(spec.interface, "udp_multicast")
        host, robot, sniffer = open_side(spec, "host"), open_side(spec, "robot"), open_side(spec, "sniffer")
        try:
            host["can1"].send(can.Message(arbitration_id=1, data=b"\x01\x02", is_extended_id=False))
            robot["can1"].send(can.Message(arbitration_id=0, data=b"\x03", is_extended_id=False))
            self.assertEqual([bytes(m.data) for m in drain(robot["can1"])], [b"\x01\x02"])
            self.assertEqual([bytes(m.data) for m in drain(host["can1"])], [b"\x03"])
            self.assertEqual(sorted(bytes(m.data) for m in drain(sniffer["can1"])), [b"\x01\x02", b"\x03"])
            self.assertEqual(drain(host["can0"], 0.1) + drain(robot["can0"], 0.1), [])  # another bus
        finally:
            for side in (host, robot, sniffer):
                for b in side.values():
                    b.shutdown()

    def test_batches_are_python_cans_own_message_maps(self):
        # send_batch builds the maps itself (no can.Message per frame): the bytes must stay python-can's.
        frames = [(0x123, bytes(range(8))), (5, b""), (0x7FF, bytearray(b"\x09\x0a")), (0x10, [1, 2, 3])]
        own = [pack_message(can.Message(arbitration_id=a, data=d, is_extended_id=False)) for a, d in frames]
        self.assertEqual(_PACKER.pack(_message_map(*frames[0])), own[0])
        self.assertEqual(_PACKER.pack([_message_map(a, d) for a, d in frames]),
                         _PACKER.pack_array_header(len(own)) + b"".join(own))

    def test_a_batch_longer_than_a_receive_buffer_arrives_whole(self):
        """A robot catching up after a lag answers many frames to a bus in one step: they go out in
        datagrams python-can's own receiver can read (<= MAX_DATAGRAM), and none is lost or cut."""
        frames = [(0x100 + k, bytes([k % 256] * 8)) for k in range(60)]
        packed = [pack_message(can.Message(arbitration_id=a, data=d, is_extended_id=False)) for a, d in frames]
        chunks = datagrams(packed)
        self.assertGreater(len(chunks), 1)
        self.assertTrue(all(len(c) <= MAX_DATAGRAM for c in chunks))
        spec = new_link_spec(CFG.virtual, list(CFG.buses))
        host, robot, sniffer = open_side(spec, "host"), open_side(spec, "robot"), open_side(spec, "sniffer")
        try:
            robot["can2"].send_batch(frames)
            got, end = [], time.monotonic() + 1.0
            while len(got) < len(frames) and time.monotonic() < end:
                got += host["can2"].recv_batch()
                time.sleep(0.005)
            self.assertEqual([(a, d) for a, d, _, _ in got], frames)
            self.assertFalse(any(bad for *_, bad in got))
            heard = [(m.arbitration_id, bytes(m.data)) for m in drain(sniffer["can2"])]
            self.assertEqual(heard, frames)  # python-can's receiver: every frame, in order
        finally:
            for side in (host, robot, sniffer):
                for b in side.values():
                    b.shutdown()

    def test_ports_of_two_buses_never_meet(self):
        spec = LinkSpec("udp_multicast", ("a", "b"), base_port=40000)
        self.assertEqual((spec.ports("a"), spec.ports("b")), ((40000, 40001), (40002, 40003)))


class SeparateProcessTest(unittest.TestCase):
    def test_stands_up_and_ends_with_every_drive_out_of_motor_mode(self):
        s = run_session(patient(), "virtual", 1.5)
        skip_if_tick_over(self, s, 2.0, "a 1.5 s run at 500 Hz without a deadline trip")
        self.assertTrue(s["startup"]["ok"], s["faults"])
        self.assertEqual(s["bus"], "virtual")
        self.assertEqual(s["stop"]["kind"], "end", s["faults"])
        self.assertGreater(s["loop"]["imu_samples"], 100)  # MIP packets, parsed by the robot's driver
        v = s["virtual"]
        self.assertEqual(v["process"], "separate")
        self.assertEqual(v["active_drives"], [])
        self.assertGreater(v["received"], 16 * 500)

    def test_a_robot_process_that_dies_looks_like_silent_drives_and_the_host_goes_safe(self):
        killed, heard = {}, {}

        def on_tick(t, run):
            if t >= 1.0 and not killed:
                killed["t"] = t
                run.vrobot.kill()
            hw = run.station.hardware
            heard["last"] = hw.GetMyContextFromRoot(run.context).get_discrete_state(hw._heard).get_value().copy()

        s = run_session(patient(), "virtual", 3.0, on_tick=on_tick)
        self.assertTrue(s["startup"]["ok"], s["faults"])
        self.assertTrue(killed)
        first = s["faults"][0]
        self.assertGreaterEqual(first["t"], killed["t"], s["faults"])
        self.assertLess(first["t"], killed["t"] + 0.3)  # motor_timeout 0.2 s
        self.assertIn("silent > 200 ms", first["cause"])
        # Which silent device trips first depends on where in their polling the child died: the IMU
        # alone (its last packet read a tick before the drives' last frames: 1 run in 6 at main),
        # the wheels alone, or several. That every drive and the IMU fell silent at the kill is
        # what counts: each was last heard within 50 ms before it and at most 2 ticks after.
        self.assertRegex(first["cause"], r"(FR|FL|HR|HL)_(abad|hip|knee|wheel)|imu")
        last = heard["last"]
        self.assertTrue(((last > killed["t"] - 0.05) & (last <= killed["t"] + 0.004 + 1e-9)).all(),
                        (killed, last.round(4).tolist()))
        self.assertEqual((s["loop"]["final_mode"], s["stop"]["kind"], s["stop"]["exit_code"]), ("OFF", "fault", 1))
        self.assertTrue(s["virtual"]["died"])

    def test_needs_real_time(self):
        from hybrid_drake.app.hardware_run import check_run
        from hybrid_drake.config.typed_yaml import ConfigError

        with self.assertRaises(ConfigError) as ctx:
            check_run(dataclasses.replace(CFG, realtime_rate=0.0), "hw.yaml", "virtual", 0.1)
        self.assertEqual((ctx.exception.file, ctx.exception.key), ("hw.yaml", "realtime_rate"))
        check_run(dataclasses.replace(CFG, realtime_rate=0.0), "hw.yaml", "virtual-lockstep", 0.1)


if __name__ == "__main__":
    unittest.main()
