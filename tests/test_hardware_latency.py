"""The machine's floor (`hybrid-drake hardware CONFIG --latency-check S`): the empty loop counts with
the watchdog's rule, drops the slots it missed, and the command runs through the CLI."""

from __future__ import annotations

import subprocess
import sys
import time
import unittest
from unittest import mock

import pytest

from hybrid_drake.hardware.loading import bundled_config_path
from hybrid_drake.hardware.timing import latency, latency_load

# Measures this machine's timing: scripts/test.sh runs it alone (pyproject's `quiet` marker).
pytestmark = pytest.mark.quiet

CONFIG = str(bundled_config_path())


class EmptyLoopTest(unittest.TestCase):
    RATE = 50.0  # Hz: 20 ms slots, so the machine's own wake-up latency (ms) misses none of them

    def run_with_delays(self, delays: dict[int, float], seconds: float = 0.6) -> dict:
        """The empty loop with `delays[k]` s slept after the k-th wake-up (a stalled tick)."""
        calls = []

        def sleep_until(wall: float) -> None:
            calls.append(wall)
            latency.time.sleep(max(0.0, wall - time.perf_counter()))
            time.sleep(delays.get(len(calls) - 1, 0.0))

        with mock.patch.object(latency, "sleep_until", sleep_until):
            return latency.empty_loop_latency(self.RATE, seconds, slack=1.0, max_missed=5)

    def test_a_hiccup_misses_its_slots_and_the_loop_goes_on_on_schedule(self):
        r = self.run_with_delays({5: 0.070})  # 70 ms late: 3 slots of 20 ms
        self.assertEqual(r["deadline_misses"], 3, r)
        self.assertEqual((r["longest_streak"], r["would_trip"]), (3, 0), r)
        self.assertEqual(r["ticks"], 30)
        # Slots dropped, not caught up: the wake-up after the late one is on time again.
        self.assertGreater(r["wake_max_ms"], 70.0)
        self.assertLess(r["wake_p50_ms"], 5.0)

    def test_a_stall_of_five_slots_would_trip_the_watchdog(self):
        r = self.run_with_delays({5: 0.110})  # 110 ms: 5 slots
        self.assertEqual((r["deadline_misses"], r["longest_streak"], r["would_trip"]), (5, 5, 1), r)

    def test_a_streak_that_goes_on_trips_once(self):
        r = self.run_with_delays({5: 0.110, 6: 0.110})  # two stalled ticks in a row: 10 slots
        self.assertEqual((r["deadline_misses"], r["longest_streak"], r["would_trip"]), (10, 10, 1), r)

    def test_without_delays_nothing_is_missed_at_this_rate(self):
        r = self.run_with_delays({})
        self.assertEqual(r["deadline_misses"], 0, r)
        self.assertLess(r["cpu_core"], 0.5)  # it sleeps: the empty loop is not a spin

    def test_the_loaded_loop_spins_its_work_in_each_slot(self):
        r = latency.empty_loop_latency(self.RATE, 0.6, slack=1.0, max_missed=5, work_s=0.010)
        self.assertEqual(r["deadline_misses"], 0, r)
        # 10 ms of CPU in each 20 ms slot: half a core (a loaded machine gives the thread less).
        self.assertGreater(r["cpu_core"], 0.3, r)
        self.assertLess(r["cpu_core"], 0.6, r)


class LoadTest(unittest.TestCase):
    def test_a_duty_spins_its_share_and_keeps_its_schedule(self):
        duty = latency_load.Duty("test", period_s=0.010, work_s=0.004, priority=0)
        cpu0, wall0 = time.thread_time(), time.perf_counter()
        r = latency_load.duty_loop(duty, 0.5)
        cpu, wall = time.thread_time() - cpu0, time.perf_counter() - wall0
        self.assertEqual(r["ticks"], 50)
        self.assertAlmostEqual(wall, 0.5, delta=0.1)  # slots, not back to back
        self.assertGreater(cpu / wall, 0.25)  # 0.4 of a core asked
        self.assertLess(cpu / wall, 0.55)
        self.assertEqual(set(r), {"ticks", "wake_p99_ms", "wake_max_ms", "late"})

    def test_the_neighbours_are_the_virtual_robots_and_the_mpc_workers(self):
        robot, mpc = latency_load.neighbours(0.001, 70, 75)
        self.assertEqual((robot.period_s, robot.priority), (0.001, 70))
        self.assertAlmostEqual(robot.work_s, latency_load.ROBOT_DUTY * 0.001)
        self.assertEqual((mpc.period_s, mpc.work_s, mpc.priority), (1.0 / 80.0, latency_load.MPC_SOLVE_S, 75))

    def test_the_load_processes_run_and_report_then_go(self):
        duties = [latency_load.Duty("a", 0.010, 0.002, 0), latency_load.Duty("b", 0.020, 0.002, 0)]
        with latency_load.Load(duties, 0.3) as load:
            procs = list(load._procs)
            self.assertTrue(all(p.is_alive() for p in procs))
            load.go()
            results = load.results()
        self.assertEqual([r["ticks"] for r in results], [30, 15])
        self.assertEqual(load.scheduling, ["normal", "normal"])
        self.assertFalse(any(p.is_alive() for p in procs))


class LatencyCheckCommandTest(unittest.TestCase):
    def test_the_command_prints_the_floor(self):
        proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "hardware", CONFIG,
                               "--latency-check", "0.5"], capture_output=True, text=True, timeout=120)
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertIn("empty loop: 250 ticks", proc.stdout)
        self.assertRegex(proc.stdout, r"deadline misses: \d+ \([\d.]+ per minute\), longest streak \d+")

    def test_the_command_with_load_prints_the_neighbours(self):
        proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "hardware", CONFIG,
                               "--latency-check", "0.5", "--with-load"], capture_output=True, text=True, timeout=120)
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertIn("loop spinning 1.00 ms a tick: 250 ticks", proc.stdout)
        self.assertRegex(proc.stdout, r"load: virtual robot, 0.70 ms every 1.00 ms, .*: wake-up p99 [\d.]+ ms")
        self.assertRegex(proc.stdout, r"load: MPC worker, 2.00 ms every 12.50 ms, .*of 40 more than a period late")

    def test_with_load_without_the_check_is_one_line_and_exit_2(self):
        proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "hardware", CONFIG,
                               "--with-load"], capture_output=True, text=True, timeout=120)
        self.assertEqual(proc.returncode, 2, proc.stderr)
        self.assertEqual(len(proc.stderr.strip().splitlines()), 1, proc.stderr)
        self.assertIn("--with-load", proc.stderr)

    def test_bad_seconds_is_one_line_and_exit_2(self):
        for bad in ("nan", "0", "-1", "inf"):
            proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "hardware", CONFIG,
                                   "--latency-check", bad], capture_output=True, text=True, timeout=120)
            self.assertEqual(proc.returncode, 2, (bad, proc.stderr))
            self.assertEqual(len(proc.stderr.strip().splitlines()), 1, proc.stderr)
            self.assertIn("--latency-check", proc.stderr)


if __name__ == "__main__":
    unittest.main()
