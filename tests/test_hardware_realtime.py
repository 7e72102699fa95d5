"""The loop's scheduling (hardware config `realtime:`): asked for, reported, restored."""

from __future__ import annotations

import os
import unittest

import pytest

from hybrid_drake.hardware.timing.realtime import PM_QOS_DEVICE, RealtimeConfig, realtime

# Measures this machine's timing: scripts/test.sh runs it alone (pyproject's `quiet` marker).
pytestmark = pytest.mark.quiet


def open_files() -> set[str]:
    fds = "/proc/self/fd"
    out = set()
    for fd in os.listdir(fds):
        try:
            out.add(os.readlink(os.path.join(fds, fd)))
        except OSError:  # the listing's own descriptor, closed by now
            pass
    return out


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

    def test_the_wake_up_latency_request_is_held_while_the_loop_runs(self):
        with realtime(RealtimeConfig(cpu_wakeup_latency_us=0), apply=True) as got:
            if "cpu_wakeup_latency" in got:  # root: the request is an open file of this process
                self.assertEqual(got["cpu_wakeup_latency"], "0 us")
                self.assertIn(PM_QOS_DEVICE, open_files())
            else:
                self.assertTrue(any("wake-up latency 0 us refused" in w for w in got["warnings"]), got)
        self.assertNotIn(PM_QOS_DEVICE, open_files())  # and ends with it
        with realtime(RealtimeConfig(), apply=True) as got:  # -1: not asked for
            self.assertNotIn("cpu_wakeup_latency", got)
            self.assertNotIn(PM_QOS_DEVICE, open_files())

    def test_config_ranges(self):
        self.assertEqual(RealtimeConfig(80, []).check(), [])
        self.assertEqual([k for k, _ in RealtimeConfig(99, []).check()], ["fifo_priority"])
        self.assertEqual([k for k, _ in RealtimeConfig(0, [-1]).check()], ["cpus"])
        self.assertEqual([k for k, _ in RealtimeConfig(0, [0, 0]).check()], ["cpus"])
        for bad in (-2, 100_001):
            self.assertEqual([k for k, _ in RealtimeConfig(0, [], bad).check()], ["cpu_wakeup_latency_us"])
        self.assertEqual(RealtimeConfig(0, [], 0).check(), [])


if __name__ == "__main__":
    unittest.main()
