"""The plant's budget row from a replay of the run's own plant commands (app/plant_replay.py):
the samples a step used are picked exactly, the hold gives every step its value, and the replay
retraces a closed-loop run bit for bit (and does not when fed one step late)."""

from __future__ import annotations

import dataclasses
import unittest

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from hybrid_drake.app import plant_replay
from hybrid_drake.app.run import prepare


class StepSamplesTest(unittest.TestCase):
    def test_each_step_takes_the_sample_at_its_own_time_not_one_an_ulp_later(self):
        t2 = 2 * 0.001
        times = np.array([0.0, 0.0001, 0.0007, 0.001, 0.0017, t2, np.nextafter(t2, 1.0), 0.0021])
        values = np.arange(len(times), dtype=float)[None, :]
        got = plant_replay.inputs_at_steps(times, values, np.arange(3) * 0.001)
        np.testing.assert_array_equal(got[:, 0], [0.0, 3.0, 5.0])

    def test_the_hold_gives_every_step_its_value_the_last_one_too(self):
        steps = np.arange(5) * 0.001
        values = np.arange(10, dtype=float).reshape(5, 2)
        builder = DiagramBuilder()
        source = plant_replay._hold(builder, steps, values)
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        for j, t in enumerate(steps):
            context.SetTime(t)
            np.testing.assert_array_equal(source.get_output_port().Eval(source.GetMyContextFromRoot(context)),
                                          values[j], err_msg=f"step {j}")


class ReplayTest(unittest.TestCase):
    SIM_S = 1.2  # the stand-up and the first trot steps

    @classmethod
    def setUpClass(cls):
        cls.p = prepare("trot_while_driving")
        cls.rec = plant_replay.record(cls.p, cls.SIM_S)

    def test_the_replay_retraces_the_closed_loop_bit_for_bit(self):
        r = plant_replay.replay(self.p, self.rec, self.SIM_S)
        self.assertTrue(r["exact"], r)
        self.assertGreater(r["cpp_ms_per_sim_s"], 0.0)
        self.assertLessEqual(r["cpp_ms_per_sim_s"], r["cpu_ms_per_sim_s"])

    def test_commands_one_step_late_do_not(self):
        late = dataclasses.replace(self.rec, desired=np.vstack([self.rec.desired[:1], self.rec.desired[:-1]]))
        r = plant_replay.replay(self.p, late, self.SIM_S)
        self.assertFalse(r["exact"], r)
        self.assertGreater(r["max_state_error"], 0.0)


if __name__ == "__main__":
    unittest.main()
