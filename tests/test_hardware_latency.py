"""The machine's floor (`hybrid-drake hardware CONFIG --latency-check S`): the empty loop counts with
the watchdog's rule, drops the slots it missed, and the command runs through the CLI."""

from __future__ import annotations

import subprocess
import sys
import time
import unittest
from unittest import mock

from hybrid_drake.hardware import latency
from hybrid_drake.hardware.config import bundled_config_path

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


class LatencyCheckCommandTest(unittest.TestCase):
    def test_the_command_prints_the_floor(self):
        proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "hardware", CONFIG,
                               "--latency-check", "0.5"], capture_output=True, text=True, timeout=120)
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertIn("empty loop: 250 ticks", proc.stdout)
        self.assertRegex(proc.stdout, r"deadline misses: \d+ \([\d.]+ per minute\), longest streak \d+")

    def test_bad_seconds_is_one_line_and_exit_2(self):
        for bad in ("nan", "0", "-1", "inf"):
            proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "hardware", CONFIG,
                                   "--latency-check", bad], capture_output=True, text=True, timeout=120)
            self.assertEqual(proc.returncode, 2, (bad, proc.stderr))
            self.assertEqual(len(proc.stderr.strip().splitlines()), 1, proc.stderr)
            self.assertIn("--latency-check", proc.stderr)


if __name__ == "__main__":
    unittest.main()
