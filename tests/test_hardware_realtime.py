"""The loop's scheduling (hardware config `realtime:`): asked for, reported, restored."""

from __future__ import annotations

import os
import unittest

from hybrid_drake.hardware.realtime import RealtimeConfig, realtime


class RealtimeTest(unittest.TestCase):
    def test_got_what_was_permitted_and_said_so(self):
        before = (os.sched_getscheduler(0), os.sched_getaffinity(0))
        cpu = min(before[1])
        with realtime(RealtimeConfig(fifo_priority=1, cpus=[cpu]), apply=True) as got:
            if got["scheduler"] == "SCHED_FIFO 1":
                self.assertEqual(os.sched_getscheduler(0), os.SCHED_FIFO)
            else:  # not permitted here: a warning that says so, and normal scheduling
                self.assertTrue(any("SCHED_FIFO 1 refused" in w for w in got["warnings"]), got)
            self.assertEqual(got["cpus"], [cpu])
        self.assertEqual((os.sched_getscheduler(0), os.sched_getaffinity(0)), before)
        with realtime(RealtimeConfig(fifo_priority=80), apply=False) as got:
            self.assertIn("not applied", got["scheduler"])
            self.assertEqual(os.sched_getscheduler(0), before[0])

    def test_config_ranges(self):
        self.assertEqual(RealtimeConfig(80, []).check(), [])
        self.assertEqual([k for k, _ in RealtimeConfig(99, []).check()], ["fifo_priority"])
        self.assertEqual([k for k, _ in RealtimeConfig(0, [-1]).check()], ["cpus"])
        self.assertEqual([k for k, _ in RealtimeConfig(0, [0, 0]).check()], ["cpus"])


if __name__ == "__main__":
    unittest.main()
