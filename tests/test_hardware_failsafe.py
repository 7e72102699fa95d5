"""Issue 8: the hardware diagram fails safe, on the virtual bus.

For each fault: no frame outside the limits and no non-finite value ever sent (every frame
of the run checked), every drive damped, every drive out of motor mode at the end, and the
fault named in the summary and in the exit code. Runs are unpaced (realtime_rate 0), so no
assertion here depends on the machine's speed.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import unittest

import numpy as np
import test_hardware_virtual as hv

from hybrid_drake.config.exit_codes import EXIT_FAULT, EXIT_INTERNAL
from hybrid_drake.diagrams.hardware import run_session
from hybrid_drake.hardware.config import InjectedFault
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.robot.session import new_virtual_prefix
from hybrid_drake.hardware.virtual.virtual_robot import AXIS_ERROR_WATCHDOG

CFG, PERIOD = hv.CFG, hv.PERIOD
WHEELS = {i for i, j in enumerate(CFG.joints) if j.driver == "odrive"}


def with_faults(*faults: InjectedFault):
    return dataclasses.replace(CFG, faults=list(faults))


class FailsafeCase(unittest.TestCase):
    def assert_safe_end(self, run: hv.VirtualRun, kind: str, exit_code: int) -> None:
        """Frames checked, every drive's last frame takes it out of motor mode, the emulated
        drives agree, and the summary names why with the right exit code."""
        self.assertGreater(hv.check_every_frame(self, run), 16 * 100)
        last = {}
        for _, i, k, _ in run.host_frames():
            if k not in ("estop",):
                last[i] = k
        for i, j in enumerate(CFG.joints):
            want = "exit_motor_mode" if j.driver == "mini_cheetah" else f"axis_state_{odrive.AxisState.IDLE}"
            self.assertEqual(last.get(i), want, j.joint)
        self.assertEqual(run.summary["virtual"]["active_drives"], [])
        self.assertEqual(run.summary["stop"]["kind"], kind, run.summary["stop"])
        self.assertEqual(run.summary["stop"]["exit_code"], exit_code)

    def first_damping(self, run: hv.VirtualRun, t_from: float) -> dict[int, float]:
        """Tick at which each joint first got a damping frame (kp 0, no feed-forward) at or after t_from."""
        out: dict[int, float] = {}
        for t, i, kind, values in run.host_frames():
            if kind == "command" and t >= t_from - 1e-9 and i not in out:
                _, v, tau, kp, _ = values
                if abs(v) < 0.02 and abs(tau) < 0.02 and (kp is None or kp < 0.2):
                    out[i] = t
        return out


class NonFiniteCommandTest(FailsafeCase):
    def _run(self, kind: str, joint: str) -> None:
        run = hv.VirtualRun(1.4, cfg=with_faults(InjectedFault(kind, 1.0, joint=joint)))
        faults = run.summary["faults"]
        self.assertEqual(len(faults), 1, faults)
        f = faults[0]
        self.assertIn("non-finite command", f["cause"])
        self.assertIn(joint, f["cause"])
        self.assertGreaterEqual(f["t"], 1.0 - 1e-9)
        self.assertLessEqual(f["t"], 1.0 + PERIOD + 1e-9)
        # Damping in the fault's own tick, for every joint; nothing but damping afterwards.
        first = self.first_damping(run, f["t"])
        self.assertEqual(set(first), set(range(16)))
        self.assertLessEqual(max(first.values()), f["t"] + 1e-9)
        hv._damping_after(self, run, f["t"])
        self.assert_safe_end(run, "fault", EXIT_FAULT)

    def test_nan_position_damps_every_joint_in_the_same_tick(self):
        self._run("nan_command", "FR_knee")

    def test_inf_wheel_velocity_damps_every_joint_in_the_same_tick(self):
        self._run("inf_command", "HL_wheel")


class WaysOutTest(FailsafeCase):
    def assert_damped_then_out(self, run: hv.VirtualRun, t_stop: float) -> None:
        """From t_stop on, each joint gets a damping frame before the frame that takes it out of
        motor mode (frame order per joint: one joint's frames are all on one bus)."""
        damped: set[int] = set()
        out: set[int] = set()
        for t, i, kind, values in run.host_frames():
            if t < t_stop - 1e-9:
                continue
            if kind == "command" and abs(values[1]) < 0.02 and abs(values[2]) < 0.02 and (
                    values[3] is None or values[3] < 0.2):
                damped.add(i)
            elif kind in ("exit_motor_mode", f"axis_state_{odrive.AxisState.IDLE}") and i not in out:
                self.assertIn(i, damped, f"{CFG.joints[i].joint} left motor mode without damping first")
                out.add(i)
        self.assertEqual(out, set(range(16)))

    def test_exception_in_a_block_damps_and_leaves_motor_mode(self):
        run = hv.VirtualRun(1.5, cfg=with_faults(InjectedFault("block_exception", 1.0)))
        s = run.summary
        self.assertEqual(s["faults"][-1]["block"], "command_faults")
        self.assertIn("InjectedError", s["faults"][-1]["cause"])
        self.assertIn("command_faults", s["stop"]["text"])
        self.assertLess(s["loop"]["duration_s"], 1.0 + 2 * PERIOD)
        self.assert_damped_then_out(run, 1.0)
        self.assert_safe_end(run, "exception", EXIT_INTERNAL)

    def test_bus_error_damps_and_leaves_motor_mode(self):
        # can1's reads fail from t = 1 s on (bus-off), in the loop and in the shutdown.
        run = hv.VirtualRun(1.5, cfg=with_faults(InjectedFault("bus_off", 1.0, bus="can1")))
        self.assertIn("bus error", run.summary["stop"]["text"])
        self.assert_damped_then_out(run, 1.0)
        self.assert_safe_end(run, "bus", EXIT_FAULT)

    def _signal_at(self, signum: int, t: float = 1.0, duration: float = 1.5) -> hv.VirtualRun:
        return hv.VirtualRun(duration, actions={t: lambda r, _: os.kill(os.getpid(), signum)})

    def test_sigterm_damps_and_leaves_motor_mode(self):
        run = self._signal_at(signal.SIGTERM)
        self.assertEqual([f["cause"] for f in run.summary["faults"]], ["SIGTERM"])
        self.assertLess(run.summary["loop"]["duration_s"], 1.0 + 2 * PERIOD)
        self.assert_damped_then_out(run, 1.0)
        self.assert_safe_end(run, "signal", 128 + signal.SIGTERM)

    def test_sigint_damps_and_leaves_motor_mode(self):
        run = self._signal_at(signal.SIGINT)
        self.assertEqual([f["cause"] for f in run.summary["faults"]], ["SIGINT"])
        self.assert_damped_then_out(run, 1.0)
        self.assert_safe_end(run, "signal", 128 + signal.SIGINT)

    def test_second_sigint_during_shutdown_stops_the_drives_at_once(self):
        calls = {"n": 0, "loop_over": False}

        def first(r, _):
            calls["loop_over"] = True
            os.kill(os.getpid(), signal.SIGINT)

        def patch(vrobot):
            advance_by = vrobot.advance_by

            def counting(dt):  # the loop uses advance_to: after the first signal, this is the shutdown
                if calls["loop_over"]:
                    calls["n"] += 1
                    if calls["n"] == 10:
                        os.kill(os.getpid(), signal.SIGINT)
                advance_by(dt)

            vrobot.advance_by = counting

        run = hv.VirtualRun(1.5, actions={1.0: first}, before_start=patch)
        causes = [f["cause"] for f in run.summary["faults"]]
        self.assertEqual(causes[0], "SIGINT")
        self.assertIn("second signal during damping: e-stop", causes)
        self.assertLess(calls["n"], CFG.safety.shutdown_damping / PERIOD)  # damping was cut short
        estops = {i for _, i, kind, _ in run.host_frames() if kind == "estop"}
        self.assertEqual(estops, WHEELS)
        self.assert_damped_then_out(run, 1.0)
        self.assert_safe_end(run, "signal", 128 + signal.SIGINT)

    def test_latched_fault_damps_then_leaves_motor_mode_and_ends_the_loop(self):
        run = hv.VirtualRun(3.0, cfg=with_faults(InjectedFault("silent", 1.0, joint="HR_abad")))
        s = run.summary
        self.assertEqual(len(s["faults"]), 1, s["faults"])
        t_fault = s["faults"][0]["t"]
        self.assertEqual(s["loop"]["final_mode"], "OFF")
        self.assertAlmostEqual(s["loop"]["duration_s"], t_fault + CFG.safety.shutdown_damping, delta=2 * PERIOD)
        hv._damping_after(self, run, t_fault)
        self.assertIn("HR_abad", s["stop"]["text"])
        self.assert_safe_end(run, "fault", EXIT_FAULT)


class DriveTimeoutTest(unittest.TestCase):
    def test_drives_go_safe_on_their_own_when_the_host_goes_silent(self):
        """What a SIGKILL of the host (or a cut cable) leaves: the drives' last command and no
        more frames. Here every host bus swallows frames from t = 1 s on, shutdown included."""
        killed = {}
        run = hv.VirtualRun(1.5, cfg=with_faults(InjectedFault("host_gone", 1.0)),
                            actions={1.0: lambda r, _: killed.setdefault("t", r.vrobot.time)})
        s = run.vrobot.drive_states()
        sc = CFG.safety
        dt = CFG.virtual.plant.time_step
        for i, j in enumerate(CFG.joints):
            timeout = sc.odrive_watchdog_timeout if i in WHEELS else sc.mini_cheetah_can_timeout
            # The last frame reached the drive within a tick of the kill; its own stop one
            # timeout later (to the emulator's 1 ms step).
            self.assertGreater(s.timeout_at[i] - killed["t"], timeout - PERIOD - 1e-9, j.joint)
            self.assertLessEqual(s.timeout_at[i] - killed["t"], timeout + 2 * dt + 1e-9, j.joint)
            if i in WHEELS:  # ODrive: idle, with WATCHDOG_TIMER_EXPIRED
                self.assertFalse(s.active[i], j.joint)
                self.assertTrue(s.axis_error[i] & AXIS_ERROR_WATCHDOG, j.joint)
            else:  # Mini Cheetah: commands zeroed, limp (its firmware stays in motor mode)
                self.assertEqual((s.kp[i], s.kd[i], s.tau[i]), (0.0, 0.0, 0.0), j.joint)

    def test_drive_timeouts_must_sit_between_the_host_watchdog_and_one_second(self):
        for k, v in (("odrive_watchdog_timeout", 0.01), ("mini_cheetah_can_timeout", 5.0),
                     ("odrive_watchdog_timeout", float("nan"))):
            bad = dataclasses.replace(CFG.safety, **{k: v})
            self.assertIn(k, [key for key, _ in bad.check()])
        self.assertEqual(dataclasses.replace(CFG.safety, mini_cheetah_can_timeout=None).check(), [])


class RandomSigintTest(unittest.TestCase):
    RUNS = int(os.environ.get("HYBRID_DRAKE_SIGINT_RUNS", "100"))

    def test_sigint_at_random_times_leaves_no_drive_in_motor_mode(self):
        """SIGINT from another thread at a random wall time: while the diagram is built, during
        start-up, in the loop, during shutdown or after the run (those land in this test's own
        handler). Every time, every emulated drive ends out of motor mode and nothing raises."""
        rng = np.random.default_rng(8)
        outside = []
        old = signal.signal(signal.SIGINT, lambda *_: outside.append(1))
        outcomes: dict[str, int] = {}
        try:
            for k in range(self.RUNS):
                robots = []
                # A short run takes about a second of wall time here (more on a slower machine).
                fired = threading.Event()

                def fire(fired=fired):
                    fired.set()
                    os.kill(os.getpid(), signal.SIGINT)

                timer = threading.Timer(rng.uniform(0.0, 0.9), fire)
                timer.start()
                try:
                    s = run_session(CFG, True, 0.2, prefix=new_virtual_prefix(), realtime_rate=0.0,
                                    before_start=robots.append)
                finally:
                    timer.cancel()
                    timer.join()
                self.assertEqual(s["virtual"]["active_drives"], [], (k, s["faults"]))
                self.assertFalse(robots[0].drive_states().active.any(), k)
                if s["stop"]["kind"] == "signal":
                    phase = s["stop"]["text"].split(" at ")[0]
                else:  # not yet sent when the run ended, or landed in the shutdown (which goes on)
                    phase = "during shutdown" if fired.is_set() else "not sent (the run was over)"
                outcomes[phase] = outcomes.get(phase, 0) + 1
        finally:
            signal.signal(signal.SIGINT, old)
        print(f"random SIGINT outcomes: {outcomes}, {len(outside)} outside the run")
        self.assertEqual(sum(outcomes.values()), self.RUNS)


if __name__ == "__main__":
    unittest.main()
