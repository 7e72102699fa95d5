"""The hardware diagram against the simulated robot on python-can's virtual bus.

Runs are short in simulated time and not paced (realtime_rate 0), so they are
deterministic and fast; one CLI run and the benchmark run in real time.
Every frame any host sends is captured by a sniffer on each virtual channel and checked.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tempfile
import unittest
from pathlib import Path

import can
import numpy as np
from pydrake.systems.framework import DiagramBuilder

from hybrid_drake.app.hardware_bench import run_loop_benchmark
from hybrid_drake.app.hardware_run import run_hardware
from hybrid_drake.config.controller_config import JointGains, load_controller_config
from hybrid_drake.config.scenario import CommandEntry, PlantConfig
from hybrid_drake.config.sensors_config import SensorsConfig
from hybrid_drake.diagrams.hardware import build_hardware_diagram, run_session
from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config
from hybrid_drake.hardware.protocols import mini_cheetah_motor as mc
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.protocols.errors import MalformedFrame
from hybrid_drake.hardware.protocols.imu import SimulatedImu
from hybrid_drake.hardware.robot import safety
from hybrid_drake.hardware.robot.session import new_virtual_prefix
from hybrid_drake.hardware.virtual.virtual_robot import AXIS_ERROR_ESTOP
from hybrid_drake.model.commands import USER_COMMAND_SIZE
from hybrid_drake.model.robot_interface import ROBOT_INPUTS, ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.sim.plant import add_plant, add_sensors

CFG = load_hardware_config(bundled_config_path())
ROBOT = RobotModel.load(CFG.robot)
LIM = safety.JointLimits.from_config(CFG, ROBOT)
PERIOD = 1.0 / CFG.loop_rate_hz


class Sniffer:
    """Listens on every virtual channel; frames are tagged with the loop time they were seen at."""

    def __init__(self, prefix: str):
        self.buses = {name: can.Bus(interface="virtual", channel=f"{prefix}-{name}") for name in CFG.buses}
        self.frames: list[tuple[float, str, can.Message]] = []

    def drain(self, t: float) -> None:
        for name, bus in self.buses.items():
            while (msg := bus.recv(0.0)) is not None:
                self.frames.append((t, name, msg))

    def close(self) -> None:
        for bus in self.buses.values():
            bus.shutdown()


def decode_host_frame(bus: str, msg: can.Message):
    """(joint index, kind, joint-side values) of a host -> drive frame; None for drive -> host."""
    for i, j in enumerate(CFG.joints):
        if j.bus != bus:
            continue
        d, g, z = j.direction, j.gear_ratio, j.zero_offset
        if j.driver == "mini_cheetah" and msg.arbitration_id == j.id:
            kind = mc.classify_command(bytes(msg.data))
            if kind is not mc.FrameKind.COMMAND:
                return i, kind.value, None
            c = mc.unpack_command(bytes(msg.data), CFG.ranges_of(j))
            return i, "command", (d * c.position / g + z, d * c.velocity / g, d * c.torque_ff * g,
                                  c.kp * g**2, c.kd * g**2)
        if j.driver == "odrive" and odrive.split_id(msg.arbitration_id)[0] == j.id:
            f = odrive.decode(msg.arbitration_id, bytes(msg.data), msg.is_remote_frame)
            if f.cmd in (odrive.Cmd.HEARTBEAT, odrive.Cmd.GET_ENCODER_ESTIMATES):
                return None
            if f.cmd is odrive.Cmd.SET_INPUT_VEL:
                return i, "command", (0.0, d * f.signals["Input_Vel"] * 2 * math.pi / g,
                                      d * f.signals["Input_Torque_FF"] * g, 0.0, None)
            if f.cmd is odrive.Cmd.SET_AXIS_STATE:
                return i, f"axis_state_{int(f.signals['Axis_Requested_State'])}", None
            if f.cmd is odrive.Cmd.SET_VEL_GAINS:
                return i, "vel_gains", f.signals["Vel_Gain"] * g**2 / (2 * math.pi)
            return i, f.cmd.name.lower(), f.signals
    return None  # a drive's reply


class VirtualRun:
    """One run_session on a fresh set of virtual channels, with a sniffer and hooks."""

    def __init__(self, duration: float, commands=(), actions=None, before_start=None, cfg=CFG):
        self.prefix = new_virtual_prefix()
        self.sniffer = Sniffer(self.prefix)
        self.samples: dict[float, np.ndarray] = {}
        self.vrobot = None
        actions = dict(actions or {})

        def on_tick(t: float, run) -> None:
            self.vrobot = run.vrobot
            # Frames sent since the last call: by the loop's latest tick, the last k * PERIOD
            # before t (the monitor runs after a step; an update at t runs in the next one).
            self.sniffer.drain((math.ceil(t / PERIOD - 1e-6) - 1) * PERIOD)
            for at in [a for a in actions if t >= a - 1e-9]:
                actions.pop(at)(run, self)
            if abs(t / 0.1 - round(t / 0.1)) < 1e-6:
                self.samples[round(t, 3)] = run.vrobot.base_position().copy()

        cfg = dataclasses.replace(cfg, commands=list(commands))
        try:
            self.summary = run_session(cfg, True, duration, prefix=self.prefix, on_tick=on_tick,
                                       realtime_rate=0.0, before_start=before_start)
            self.sniffer.drain(math.inf)
        finally:
            self.sniffer.close()

    def host_frames(self):
        for t, bus, msg in self.sniffer.frames:
            try:
                d = decode_host_frame(bus, msg)
            except MalformedFrame:  # the garbage a test injected
                continue
            if d is not None:
                yield (t, *d)


def check_every_frame(test: unittest.TestCase, run: VirtualRun) -> int:
    """Every command frame the host sent is finite and within the joint limits (to one LSB);
    returns how many were checked."""
    checked = 0
    for _, i, kind, values in run.host_frames():
        j = CFG.joints[i]
        if kind == "command":
            q, v, tau, kp, kd = values
            test.assertTrue(all(math.isfinite(x) for x in values if x is not None), f"{j.joint}: {values}")
            if j.driver == "odrive":
                q, kp, kd = 0.0, 0.0, 0.0
                bad = safety.within_limits(LIM, i, LIM.q_lower[i] if np.isfinite(LIM.q_lower[i]) else 0.0,
                                           v, tau, kp, kd, (0.0, 1e-4, 1e-5, 0.0, 0.0))
            else:
                lsb = mc.resolution(CFG.ranges_of(j))
                g = j.gear_ratio
                tol = (lsb.position / g, lsb.velocity / g, lsb.torque_ff * g, lsb.kp * g**2, lsb.kd * g**2)
                bad = safety.within_limits(LIM, i, q, v, tau, kp, kd, tol)
            test.assertEqual(bad, [], f"{j.joint}: {values}")
            checked += 1
        elif kind == "vel_gains":
            test.assertTrue(0.0 <= values <= max(LIM.kd[i], LIM.damping_kd[i]) + 1e-6, f"{j.joint}: {values}")
    return checked


class HardwareVirtualBusTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        garbage = [(0x000, b"\x01\x02\x03", False), (0x7F0, bytes(8), False), (0x089, b"\x00\x01", False),
                   (0x12345, bytes(8), True), (0x000, bytes.fromhex("097fff7ff7ff"), False)]

        def inject(run, vrun):
            bus = can.Bus(interface="virtual", channel=f"{vrun.prefix}-can0")
            for arb, data, ext in garbage:
                bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=ext))
            bus.shutdown()

        cls.n_garbage = len(garbage)
        cls.vrun = VirtualRun(2.6, commands=[CommandEntry(t=1.3, drive_velocity=[0.4, 0.0])], actions={0.6: inject})

    def test_stands_up_and_drives_with_the_hold_behaviour(self):
        s = self.vrun.summary
        self.assertTrue(s["startup"]["ok"])
        self.assertEqual(s["faults"], [])
        self.assertGreater(self.vrun.samples[1.2][2], 0.28)  # standing: body near p_def = 0.32 m
        self.assertGreater(self.vrun.samples[2.6][2], 0.28)
        self.assertGreater(self.vrun.samples[2.6][0] - self.vrun.samples[1.3][0], 0.1)

    def test_malformed_frames_rejected_and_counted(self):
        self.assertGreaterEqual(self.vrun.summary["frames"]["malformed"], self.n_garbage)
        self.assertEqual(self.vrun.summary["faults"], [])

    def test_every_frame_within_limits(self):
        self.assertGreater(check_every_frame(self, self.vrun), 16 * 1000)

    def test_commands_carry_the_controller_gains(self):
        gains = load_controller_config(ROBOT.name).gains
        legs, wheels = set(), set()
        for _, i, kind, values in self.vrun.host_frames():
            j = CFG.joints[i]
            part = i % 4
            if kind == "command" and j.driver == "mini_cheetah" and values[3] > 0.0:  # RUN (damping: kp 0)
                lsb = mc.resolution(CFG.ranges_of(j))
                g2 = j.gear_ratio**2
                self.assertAlmostEqual(values[3], gains.kp_leg[part], delta=lsb.kp * g2, msg=j.joint)
                self.assertAlmostEqual(values[4], gains.kd_leg[part], delta=lsb.kd * g2, msg=j.joint)
                legs.add(i)
            elif kind == "vel_gains" and i not in wheels:  # the first is start-up's: the run's gain
                self.assertAlmostEqual(values, gains.kd_wheel, delta=1e-6, msg=j.joint)
                wheels.add(i)
        self.assertEqual(legs | wheels, set(range(16)))

    def test_run_ends_with_every_motor_out_of_motor_mode(self):
        self.assertEqual(self.vrun.summary["virtual"]["active_drives"], [])
        self.assertFalse(self.vrun.vrobot.drive_states().active.any())
        last = {}
        for _, i, kind, _ in self.vrun.host_frames():
            last[i] = kind
        for i, j in enumerate(CFG.joints):
            want = "exit_motor_mode" if j.driver == "mini_cheetah" else f"axis_state_{odrive.AxisState.IDLE}"
            self.assertEqual(last[i], want, j.joint)


def _damping_after(test: unittest.TestCase, run: VirtualRun, t_fault: float,
                   joints: set[int] | None = None) -> None:
    """Every command frame sent from the fault's tick on is a damping frame (kp 0, no feed-forward),
    and every joint in `joints` (default all 16) got one."""
    seen = set()
    for t, i, kind, values in run.host_frames():
        if kind != "command" or t < t_fault - 1e-9:
            continue
        q, v, tau, kp, kd = values
        test.assertAlmostEqual(v, 0.0, delta=0.02, msg=CFG.joints[i].joint)
        test.assertAlmostEqual(tau, 0.0, delta=0.01 * CFG.joints[i].gear_ratio, msg=CFG.joints[i].joint)
        if CFG.joints[i].driver == "mini_cheetah":
            test.assertLess(kp, 0.2)
            test.assertAlmostEqual(kd, LIM.damping_kd[i], delta=0.01)
        seen.add(i)
    test.assertEqual(seen, set(range(16)) if joints is None else joints)


class WatchdogTest(unittest.TestCase):
    def _silence(self, name: str, at: float, duration: float) -> VirtualRun:
        run = VirtualRun(duration, actions={at: lambda r, _: r.vrobot.silence(name)})
        faults = run.summary["faults"]
        self.assertEqual(len(faults), 1, faults)
        f = faults[0]
        self.assertIn(name, f["cause"])
        self.assertIn("silent", f["cause"])
        timeout = CFG.safety.imu_timeout if name == "imu" else CFG.safety.motor_timeout
        # The last message left at most one tick before the silence; the fault fires on the
        # first tick past the timeout.
        self.assertGreater(f["t"], at)
        self.assertLessEqual(f["t"], at + timeout + 2 * PERIOD + 1e-9)
        _damping_after(self, run, f["t"])
        self.assertEqual(run.summary["virtual"]["active_drives"], [])
        return run

    def test_motor_that_stops_answering_damps_every_joint(self):
        self._silence("FR_knee", 1.2, 1.5)

    def test_silent_imu_damps_every_joint(self):
        self._silence("imu", 0.4, 0.6)


class SafetySequencesTest(unittest.TestCase):
    def test_estop_stops_the_drives_and_latches(self):
        def release(r, _):
            button = r.station.estop_button
            button.get_mutable_source_value(button.GetMyMutableContextFromRoot(r.context)).SetAtIndex(0, 0.0)

        run = VirtualRun(1.8, actions={1.0: lambda r, _: r.press_estop(), 1.1: release})
        faults = run.summary["faults"]
        self.assertEqual([f["cause"] for f in faults], ["e-stop"])
        t_stop = faults[0]["t"]
        self.assertLessEqual(t_stop, 1.0 + 2 * PERIOD)
        self.assertEqual(run.summary["loop"]["final_mode"], "OFF")
        self.assertEqual(run.summary["stop"]["exit_code"], 1)
        wheels = {i for i, j in enumerate(CFG.joints) if j.driver == "odrive"}
        # The ODrives' own stop within a tick, then no set-point to a wheel; the legs damp.
        estops: dict[int, float] = {}
        for t, i, kind, _ in run.host_frames():
            if kind == "estop":
                estops.setdefault(i, t)
        self.assertEqual(set(estops), wheels)
        self.assertLessEqual(max(estops.values()), t_stop + 1e-9)
        late = [(t, i) for t, i, kind, _ in run.host_frames() if i in wheels and kind == "command" and t >= t_stop]
        self.assertEqual(late, [])
        exits = [t for t, i, kind, _ in run.host_frames() if kind == "exit_motor_mode"]
        self.assertGreaterEqual(min(exits), t_stop + CFG.safety.shutdown_damping - PERIOD)
        _damping_after(self, run, t_stop + PERIOD, set(range(16)) - wheels)
        self.assertEqual(run.summary["virtual"]["active_drives"], [])
        # Latched: releasing the button restarted nothing, and the ODrives hold their Estop error.
        s = run.vrobot.drive_states()
        self.assertTrue(all(s.axis_error[i] & AXIS_ERROR_ESTOP for i in wheels))
        self.assertEqual(sorted(n for _, n, active in s.mode_changes if active), sorted(j.joint for j in CFG.joints))

    def test_startup_fails_when_a_motor_does_not_answer(self):
        run = VirtualRun(1.0, before_start=lambda vr: vr.silence("HL_hip"))
        s = run.summary
        self.assertFalse(s["startup"]["ok"])
        self.assertNotIn("loop", s)
        self.assertEqual(len(s["faults"]), 1)
        self.assertIn("HL_hip", s["faults"][0]["cause"])
        self.assertEqual(s["virtual"]["active_drives"], [])


    def test_latency_drops_and_noise_do_not_trip_the_watchdog(self):
        rough = dataclasses.replace(CFG, virtual=dataclasses.replace(
            CFG.virtual, latency=0.0015, drop_rate=0.1, position_noise=0.002, velocity_noise=0.05, seed=3))
        run = VirtualRun(1.4, cfg=rough)
        self.assertEqual(run.summary["faults"], [])
        self.assertGreater(run.summary["virtual"]["dropped"], 500)
        self.assertGreater(run.samples[1.4][2], 0.28)

    def test_ctrl_c_damps_then_leaves_motor_mode(self):
        def interrupt(r, _):
            raise KeyboardInterrupt

        run = VirtualRun(1.5, actions={0.5: interrupt})
        s = run.summary
        self.assertEqual([f["cause"] for f in s["faults"]], ["Ctrl-C"])
        self.assertTrue(s["loop"]["interrupted"])
        _damping_after(self, run, 0.5 + PERIOD)
        self.assertEqual(s["virtual"]["active_drives"], [])

    def test_missed_deadlines_damp_every_joint(self):
        import time

        prefix = new_virtual_prefix()
        cfg = dataclasses.replace(CFG, realtime_rate=1.0)
        faults_at = []

        def on_tick(t, run):
            if t > 0.3:
                time.sleep(2.5 * PERIOD)  # a loop that cannot keep up
            faults_at.append(t)

        s = run_session(cfg, True, 0.4, prefix=prefix, on_tick=on_tick)
        causes = [f["cause"] for f in s["faults"]]
        self.assertTrue(any("deadlines" in c for c in causes), causes)
        self.assertGreaterEqual(s["timing"]["deadline_misses"], CFG.safety.max_missed_deadlines)
        self.assertEqual(s["loop"]["final_mode"], "DAMPING")


class PortParityTest(unittest.TestCase):
    def test_same_ports_as_the_simulated_robot(self):
        builder = DiagramBuilder()
        plant, _, instance = add_plant(builder, PlantConfig(), ROBOT)
        plant.Finalize()
        sim_ports = add_sensors(builder, plant, ROBOT, PERIOD, 0, SensorsConfig())
        buses = {name: can.Bus(interface="virtual", channel=f"{new_virtual_prefix()}-{name}") for name in CFG.buses}
        try:
            station = build_hardware_diagram(CFG, ROBOT, LIM, buses, SimulatedImu(), 1.0)
        finally:
            for bus in buses.values():
                bus.shutdown()
        hw = station.hardware
        hw_out = {hw.get_output_port(i).get_name(): hw.get_output_port(i).size() for i in range(hw.num_output_ports())}
        self.assertEqual(hw_out, {n: p.size() for n, p in sim_ports.items()})
        self.assertEqual(hw_out, ROBOT_OUTPUTS)
        hw_in = {hw.get_input_port(i).get_name(): hw.get_input_port(i).size() for i in range(hw.num_input_ports())}
        # joint_gains: the arbiter's per-behaviour kp/kd, as the simulation's DriveGains takes them.
        self.assertEqual({k: v for k, v in hw_in.items() if k != "estop"}, {**ROBOT_INPUTS, "joint_gains": 32})
        self.assertEqual(hw_in["joint_gains"], ctrl_out_size(station, "joint_gains"))
        self.assertEqual(plant.get_desired_state_input_port(instance).size(), ROBOT_INPUTS["joint_desired_state"])
        self.assertEqual(plant.get_actuation_input_port(instance).size(), ROBOT_INPUTS["joint_feedforward_torque"])
        ctrl = station.controller.diagram
        ctrl_in = {ctrl.get_input_port(i).get_name(): ctrl.get_input_port(i).size()
                   for i in range(ctrl.num_input_ports())}
        self.assertEqual(ctrl_in, {**ROBOT_OUTPUTS, "user_command": USER_COMMAND_SIZE})


    def test_limits_must_carry_the_controller_gains(self):
        other = safety.JointLimits.from_config(CFG, ROBOT, gains=JointGains(kp_leg=[40.0, 40.0, 40.0]))
        buses = {name: can.Bus(interface="virtual", channel=f"{new_virtual_prefix()}-{name}") for name in CFG.buses}
        try:
            with self.assertRaises(ValueError):
                build_hardware_diagram(CFG, ROBOT, other, buses, SimulatedImu(), 1.0)
        finally:
            for bus in buses.values():
                bus.shutdown()


def ctrl_out_size(station, name: str) -> int:
    return station.controller.diagram.GetOutputPort(name).size()


def fast_path(folder: str) -> Path:
    """The bundled config, unpaced (realtime_rate 0), in `folder`."""
    fast = Path(folder) / "fast.yaml"
    fast.write_text(bundled_config_path().read_text().replace("realtime_rate: 1.0", "realtime_rate: 0.0"))
    return fast


class CliAndBenchTest(unittest.TestCase):
    def test_cli_entry_point(self):
        with tempfile.TemporaryDirectory() as d:
            bad = Path(d) / "bad.yaml"
            bad.write_text(bundled_config_path().read_text() + "loop_rate: 3\n")
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                self.assertEqual(run_hardware(str(bad), "virtual", 0.2), 2)
            self.assertEqual(len(err.getvalue().strip().splitlines()), 1)
            self.assertIn("loop_rate", err.getvalue())
            with contextlib.redirect_stderr(io.StringIO()):
                self.assertEqual(run_hardware(str(bundled_config_path()), "bogus", 0.2), 2)
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                self.assertEqual(run_hardware(str(fast_path(d)), "virtual", 0.2), 2)  # its own clock: real time
            self.assertIn("realtime_rate", err.getvalue())
            sim_imu = Path(d) / "sim_imu.yaml"
            text = bundled_config_path().read_text()
            sim_imu.write_text(text.replace("driver: microstrain_mip", "driver: simulated"))
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                self.assertEqual(run_hardware(str(sim_imu), None, 0.2), 2)  # no simulated IMU on the robot
            self.assertIn("imu.driver", err.getvalue())
            fast = fast_path(d)
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                code = run_hardware(str(fast), "virtual-lockstep", 0.3)  # unpaced: in-process only
            self.assertEqual(code, 0, out.getvalue())
            self.assertIn("frames:", out.getvalue())
            self.assertIn("faults: 0", out.getvalue())

    def test_loop_benchmark_reports_period_statistics(self):
        r = run_loop_benchmark(1.0)
        for key in ("period_ms_p50", "period_ms_p99", "jitter_ms_std", "deadline_misses"):
            self.assertIsNotNone(r[key], key)
        if r["faults"]:  # a loaded machine: the deadline watchdog ends the run (damping, then out)
            self.assertTrue(all("deadlines" in f for f in r["faults"]), r["faults"])
            self.assertGreater(r["ticks"], CFG.safety.max_missed_deadlines)
        else:
            self.assertGreater(r["ticks"], 400)
        # A sanity bound only: the numbers depend on the machine's load (see the report).
        self.assertTrue(0.5 < r["period_ms_p50"] < 10.0, r)


if __name__ == "__main__":
    unittest.main()
