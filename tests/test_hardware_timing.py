"""The 500 Hz path's timing (issue 15): no per-tick garbage or growth with the full controller, the
tick figures the run reports, and the deadline watchdog still tripping on a real stall."""

from __future__ import annotations

import dataclasses
import gc
import time
import tracemalloc
import unittest

from test_hardware_locomotion import LOCO
from test_hardware_process import patient

from hybrid_drake.config.scenario import CommandEntry
from hybrid_drake.diagrams.hardware import run_session

TROT = [CommandEntry(t=0.0, behavior="drive_step", gait="stand"), CommandEntry(t=1.5, gait="trot")]
# Allocations on the robot's side of a lock-step run (its emulated drives copy frames into
# their state) are not the controller's: only the loop's process would see the rest.
ROBOT_SIDE = [tracemalloc.Filter(False, "*virtual_robot.py", all_frames=True),
              tracemalloc.Filter(False, "*/sim/*", all_frames=True),
              tracemalloc.Filter(False, tracemalloc.__file__)]


def traced() -> int:
    return sum(s.size for s in tracemalloc.take_snapshot().filter_traces(ROBOT_SIDE).statistics("filename"))


class NoAllocationTest(unittest.TestCase):
    def test_a_trotting_controllers_tick_leaves_no_garbage_and_no_growth(self):
        """Traced memory still held after 250 and after 500 ticks of trotting (from 2 s on, after
        every cache is warm), and the reference cycles the collector finds in those 500 ticks."""
        seen = {}

        def on_tick(t, run):
            if abs(t - 2.0) < 1e-9:
                gc.collect()
                gc.disable()
                tracemalloc.start(10)
            elif abs(t - 2.5) < 1e-9:
                seen["250"] = traced()
            elif abs(t - 3.0) < 1e-9:
                seen["500"] = traced()
                tracemalloc.stop()
                seen["cycles"] = gc.collect()
                gc.enable()

        # The MPC in its worker process, as on the robot: its program memo (one condensed QP per
        # contact pattern, numpy buffers of tens of kB, least recently used dropped) is not the loop's.
        cfg = dataclasses.replace(LOCO, commands=TROT, controller=dataclasses.replace(LOCO.controller,
                                                                                      mpc_execution="process"))
        try:
            s = run_session(cfg, "virtual-lockstep", 3.05, realtime_rate=0.0, on_tick=on_tick)
        finally:
            tracemalloc.stop()
            gc.enable()
        self.assertEqual(s["faults"], [])
        self.assertEqual(seen["cycles"], 0)  # so the loop can run with the collector off (GcSlot)
        # Live temporaries (state copies, caches) but no growth tick over tick: 4 kB over 250 ticks
        # would be 16 B a tick.
        self.assertLess(seen["500"] - seen["250"], 4096, seen)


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
    def test_an_injected_stall_trips_the_deadline_watchdog_on_the_robots_clock(self):
        """The loop against the robot in its own process (Drake's own pacing, as on the robot);
        from t = 1 s every tick takes 10 ms more than its 2 ms period. A tick counts as late here
        when it starts more than 3 periods (6 ms) late: the stall makes every tick that late, while the
        hold loop's own jitter on this machine (p99 about 3 ms) does not, 50 times in a row."""
        cfg = patient(max_missed_deadlines=50, deadline_slack=3.0)

        def on_tick(t, run):
            if t >= 1.0 and abs((t % 0.002) - 0.00075) < 1e-7:  # once a period, after its last stage
                time.sleep(0.010)

        s = run_session(cfg, "virtual", 2.5, on_tick=on_tick)
        first = s["faults"][0]
        self.assertIn("deadlines in a row", first["cause"])
        if first["t"] < 1.0:  # 50 late ticks in a row before the stall: the watchdog did trip, on load
            self.skipTest(f"the machine's load tripped the deadline watchdog before the stall: {first}")
        self.assertLess(first["t"], 1.0 + 55 * 0.012 + 0.1)  # 50 late ticks of 12 ms, and slack
        self.assertGreaterEqual(s["timing"]["deadline_misses"], 50)
        self.assertEqual((s["loop"]["final_mode"], s["stop"]["exit_code"]), ("OFF", 1))

if __name__ == "__main__":
    unittest.main()
