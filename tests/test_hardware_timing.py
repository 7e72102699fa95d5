"""The 500 Hz path's timing (issue 15): no per-tick garbage or growth with the full controller, the
tick figures the run reports, and the deadline watchdog still tripping on a real stall."""

from __future__ import annotations

import dataclasses
import fnmatch
import gc
import time
import tracemalloc
import unittest

import pytest
from machine_speed import skip_if_tick_over
from test_hardware_locomotion import LOCO
from test_hardware_process import patient

from hybrid_drake.config.scenario import CommandEntry
from hybrid_drake.diagrams.hardware import run_session

# Measures this machine's timing: scripts/test.sh runs it alone (pyproject's `quiet` marker).
pytestmark = pytest.mark.quiet

TROT = [CommandEntry(t=0.0, behavior="drive_step", gait="stand"), CommandEntry(t=1.5, gait="trot")]
# Allocations on the robot's side of a lock-step run (its emulated drives copy frames into
# their state) are not the controller's: only the loop's process would see the rest.
ROBOT_SIDE = [tracemalloc.Filter(False, "*virtual_robot.py", all_frames=True),
              tracemalloc.Filter(False, "*emulated_drives.py", all_frames=True),
              tracemalloc.Filter(False, "*/sim/*", all_frames=True),
              # The MPC worker's solutions in flight (pipe buffers, unpickled arrays): how many are
              # held at a sample depends on the race between the unpaced loop and the worker.
              tracemalloc.Filter(False, "*mpc_worker.py", all_frames=True),
              tracemalloc.Filter(False, "*/multiprocessing/*", all_frames=True),
              tracemalloc.Filter(False, tracemalloc.__file__)]


def traced() -> int:
    return sum(s.size for s in tracemalloc.take_snapshot().filter_traces(ROBOT_SIDE).statistics("filename"))


class NoAllocationTest(unittest.TestCase):
    def test_a_trotting_controllers_tick_leaves_no_garbage_and_no_growth(self):
        """Traced memory still held every 125 ticks from 6.0 s to 21.0 s (trotting from 1.5 s, traced
        from 2.5 s), and the reference cycles the collector finds in those ticks. Traced memory first
        rises as objects made before tracing are replaced by new ones (caches, state copies, the
        MPC's results) and then wanders: tens of kB come and go from tick to tick, and the floor of
        3 s windows moves too. Measured in a 24 s run on 15 Dec: floors of 246.7, 244.5, 240.9,
        246.6, 246.1, 252.1 kB over 6-24 s, a spread of 11 kB with no trend, the same whatever the
        span. The 4 s window of before (two 2 s halves, 4 kB) failed 2 of 3 runs on that wander.
        A leak grows with the span instead: 6000 ticks between the first and the last 3 s window."""
        LAST = 74  # the sample at 21.0 s: 2.5 s + 74 x 0.25 s
        for f in ROBOT_SIDE:  # the filters' patterns compile on first use: not inside the window
            fnmatch.fnmatch("", f.filename_pattern)
        seen = {}

        def on_tick(t, run):
            k = round((t - 2.5) / 0.25)
            if abs(t - 2.5 - 0.25 * k) > 1e-9 or not 0 <= k <= LAST:
                return
            if k == 0:
                gc.collect()
                gc.disable()
                tracemalloc.start(1)  # one frame: the sizes are the same, the tracing cheaper
            elif k >= 14:  # from 6.0 s, every 125 ticks
                seen.setdefault("held", {})[k] = traced()  # once per tick: several steps share its time
            if k == LAST:
                tracemalloc.stop()
                seen["cycles"] = gc.collect()
                gc.enable()

        # The MPC in its worker process, as on the robot: its program memo (one condensed QP per
        # contact pattern, numpy buffers of tens of kB, least recently used dropped) is not the loop's.
        cfg = dataclasses.replace(LOCO, commands=TROT, mpc_execution="process")
        try:
            s = run_session(cfg, "virtual-lockstep", 21.05, realtime_rate=0.0, on_tick=on_tick)
        finally:
            tracemalloc.stop()
            gc.enable()
        self.assertEqual(s["faults"], [])
        self.assertEqual(seen["cycles"], 0)  # so the loop can run with the collector off (GcSlot)
        # Live temporaries but no growth tick over tick: the floor of the held memory over the last
        # 3 s against the first 3 s, 6000 ticks apart. The floors wander by up to 11 kB; a leak of
        # 4 B a tick would raise it by 24 kB. Measured: an injected leak of 8 B a tick +54.7 kB;
        # three clean runs +3.9, +3.7 and -1.6 kB.
        held = [seen["held"][k] for k in sorted(seen["held"])]
        window = 12  # samples: 3 s
        self.assertLess(min(held[-window:]) - min(held[:window]), 20_000, held)


class TickFiguresTest(unittest.TestCase):
    def test_the_run_reports_its_ticks_and_collects_only_in_the_slot(self):
        s = run_session(LOCO, "virtual-lockstep", 2.2, realtime_rate=0.0)
        t = s["timing"]
        for name in ("tick_cpu", "tick_span"):
            self.assertLessEqual(t[f"{name}_p50_ms"], t[f"{name}_p99_ms"])
            self.assertLessEqual(t[f"{name}_p99_ms"], t[f"{name}_max_ms"] + 0.01)
            self.assertGreater(t[f"{name}_p50_ms"], 0.0)
        self.assertEqual(s["loop"]["gc"]["collections"], 2)  # at 1 s and 2 s of loop time
        self.assertTrue(gc.isenabled())


class StallTest(unittest.TestCase):
    # The robot's clock at a fifth of real time: each 2 ms period has 10 ms of the loop clock,
    # five times what the hold loop's tick needs even on half a loaded core, so the loop's own
    # lateness never builds up; the loop clock leaves out the lock-step robot's computation
    # (session.LoopClock), as on the robot, where it runs elsewhere.
    RATE = 0.2
    SLOT = 0.002 / RATE  # s of the loop clock a period has
    SLACK = 2.0  # periods: a tick is late when it starts more than 20 ms late
    MISSES = 5  # slots missed in a row: 50 ms without a tick
    HICCUP = 0.035  # s slept once, at 0.4 s and at 0.7 s: 3 slots missed, the loop goes on
    STALL = 0.100  # s slept in each of the stalled ticks: 10 slots
    STALLED = 12  # ticks from t = 1 s

    def test_hiccups_do_not_trip_the_watchdog_a_stall_does_and_the_loop_damps_and_shuts_down(self):
        """Two single hiccups of 35 ms (3 slots each, below the 5 in a row) leave the loop running:
        it drops the slots it missed and the next tick waits for its own (no late ticks back to
        back). From t = 1 s, ticks take 100 ms more (10 slots): the watchdog trips at the tick after
        the first (a trip before 1 s fails this test), then the loop damps for `shutdown_damping`
        and takes every drive out of motor mode."""
        cfg = patient(max_missed_deadlines=self.MISSES, deadline_slack=self.SLACK)
        stalled, hiccups, periods = [], [], []

        def after_its_last_stage(t: float) -> bool:
            return abs((t % 0.002) - 0.00075) < 1e-7

        def on_tick(t, run):
            if not after_its_last_stage(t):
                return
            periods.append((t, time.perf_counter()))
            if (t >= 0.4 and not hiccups) or (t >= 0.7 and len(hiccups) == 1):
                hiccups.append(t)
                time.sleep(self.HICCUP)
            elif t >= 1.0 and len(stalled) < self.STALLED:
                stalled.append(t)
                time.sleep(self.STALL)

        s = run_session(cfg, "virtual-lockstep", 1.7, realtime_rate=self.RATE, on_tick=on_tick)
        first = s["faults"][0]
        self.assertRegex(first["cause"], r"loop missed (\d+) deadlines in a row")
        self.assertGreaterEqual(int(first["cause"].split("missed ")[1].split()[0]), self.MISSES)
        self.assertGreaterEqual(first["t"], stalled[0], s["faults"])  # not before the stall: hiccups pass
        self.assertLessEqual(first["t"], stalled[0] + 2 * 0.002 + 1e-9, s["faults"])
        # 3 slots a hiccup, 10 at the stall (the slots of the ticks the simulated time skipped).
        self.assertGreaterEqual(s["timing"]["deadline_misses"], 2 * 3 + 10)
        # Dropped slots, not a burst: two ticks after a hiccup the loop is back on its schedule, a
        # slot apart (catching up would run them back to back, ~1 ms apart).
        h = [t for t, _ in periods].index(hiccups[0])
        gap = periods[h + 3][1] - periods[h + 2][1]
        self.assertGreater(gap, 0.5 * self.SLOT, gap)
        self.assertEqual((s["loop"]["final_mode"], s["stop"]["kind"], s["stop"]["exit_code"]), ("OFF", "fault", 1))
        self.assertGreaterEqual(s["loop"]["duration_s"], first["t"] + cfg.safety.shutdown_damping - 0.002)
        self.assertEqual(s["virtual"]["active_drives"], [])


    def test_a_loop_that_cannot_keep_up_trips_on_its_overruns(self):
        """From t = 1 s every tick takes 12 ms of its 10 ms slot: none starts a slot late for long
        (the schedule drops a slot now and then), but each overruns its period, and 5 in a row trip."""
        cfg = patient(max_missed_deadlines=self.MISSES, deadline_slack=self.SLACK)
        slow = []

        def on_tick(t, run):
            if t >= 1.0 and abs((t % 0.002) - 0.0005) < 1e-7:  # mid-tick: stand/hold's stage pending
                slow.append(t)
                time.sleep(1.2 * self.SLOT)

        s = run_session(cfg, "virtual-lockstep", 1.3, realtime_rate=self.RATE, on_tick=on_tick)
        # A slow tick is its 12 ms sleep plus the tick's own CPU: over ~1.5 ms, each also starts its
        # slot late by more, the schedule skips slots sooner, and the streak counts them too.
        skip_if_tick_over(self, s, 1.5, "tripping on the 5th overrun, not on skipped slots,")
        first = s["faults"][0]
        self.assertIn(f"loop missed {self.MISSES} deadlines in a row", first["cause"])
        tick0 = slow[0] - 0.0005  # the first slow tick's start: the 5th overrun ends tick0 + 4 periods
        self.assertGreaterEqual(first["t"], tick0 + self.MISSES * 0.002 - 1e-9, s["faults"])
        self.assertLessEqual(first["t"], tick0 + (self.MISSES + 1) * 0.002 + 1e-9, s["faults"])
        self.assertGreaterEqual(s["timing"]["overruns"], self.MISSES)


if __name__ == "__main__":
    unittest.main()
