"""The diagram plumbing of issue 10: one signal log instead of a logger per signal, and diagram
inputs wired straight to their readers instead of through PassThroughs."""

from __future__ import annotations

import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Gain, LogVectorOutput, PassThrough

from hybrid_drake.diagrams.signal_log import SignalLog
from hybrid_drake.model.input_bus import InputBus, connect


class SignalLogTest(unittest.TestCase):
    def test_each_signal_reads_back_as_its_own_logger_would(self):
        builder = DiagramBuilder()
        a = builder.AddSystem(ConstantVectorSource([1.0, 2.0]))
        b = builder.AddSystem(ConstantVectorSource([3.0, 4.0, 5.0]))
        log = SignalLog()
        log.add("a", a.get_output_port())
        log.add("b", b.get_output_port())
        with self.assertRaises(ValueError):
            log.add("a", b.get_output_port())
        log.build(builder, 0.01)
        alone = LogVectorOutput(b.get_output_port(), builder, 0.01)  # the old way, for comparison
        sim = Simulator(builder.Build())
        sim.AdvanceTo(0.05)
        logs = log.collect(sim.get_context())
        old = alone.FindLog(sim.get_context())
        self.assertEqual(logs["a"].shape, (6, 2))
        np.testing.assert_array_equal(logs["a"], np.tile([1.0, 2.0], (6, 1)))
        np.testing.assert_array_equal(logs["b"], old.data().T)
        np.testing.assert_array_equal(logs["t"], old.sample_times())
        log.clear(sim.get_mutable_context())
        self.assertEqual(log.collect(sim.get_context())["t"].size, 0)


class InputBusTest(unittest.TestCase):
    def test_inputs_reach_every_reader_and_an_unread_one_keeps_its_port(self):
        inner = DiagramBuilder()
        bus = InputBus({"x": 2, "unread": 3})
        x = bus.signals()["x"]
        double = inner.AddSystem(Gain(2.0, 2))
        same = inner.AddSystem(PassThrough(2))
        connect(inner, x, double.get_input_port())
        connect(inner, x, same.get_input_port())
        inner.ExportOutput(double.get_output_port(), "double")
        inner.ExportOutput(same.get_output_port(), "same")
        bus.export(inner)
        with self.assertRaises(RuntimeError):
            connect(inner, x, same.get_input_port())
        diagram = inner.Build()
        self.assertEqual([diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())],
                         ["x", "unread"])
        context = diagram.CreateDefaultContext()
        diagram.GetInputPort("x").FixValue(context, [1.5, -2.0])
        np.testing.assert_array_equal(diagram.GetOutputPort("double").Eval(context), [3.0, -4.0])
        np.testing.assert_array_equal(diagram.GetOutputPort("same").Eval(context), [1.5, -2.0])
