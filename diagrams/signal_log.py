"""One logger per rate: every logged signal through one Multiplexer into one VectorLogSink.

Issue 10 asks for one logger per rate instead of one per signal. A VectorLogSink is a system of
the diagram, and Drake's per-step work (next update times, time propagation, event collections)
grows with the number of systems: with 24 loggers that overhead cost about 65 ms of CPU per
simulated second of trot_while_driving (about 3750 simulator steps a second), beside their 12000
publishes a second. The Multiplexer copies the signals at the same publish time as the separate
loggers did, so the samples are the same numbers.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, OutputPort
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink


class SignalLog:
    """Named vector signals sampled at one period. `add` them, `build` once, then `collect`."""

    def __init__(self) -> None:
        self._ports: dict[str, OutputPort] = {}
        self.slices: dict[str, slice] = {}
        self.sink: VectorLogSink | None = None

    def add(self, name: str, port: OutputPort) -> None:
        if name in self._ports or self.sink is not None:
            raise ValueError(f"signal {name!r}: logged twice, or added after build()")
        self._ports[name] = port

    def build(self, builder: DiagramBuilder, period: float) -> None:
        """Adds the Multiplexer ("signal_log_mux") and the one VectorLogSink sampling it every `period` s."""
        sizes = [port.size() for port in self._ports.values()]
        mux = builder.AddNamedSystem("signal_log_mux", Multiplexer(sizes))
        start = 0
        for i, (name, port) in enumerate(self._ports.items()):
            builder.Connect(port, mux.get_input_port(i))
            self.slices[name] = slice(start, start + sizes[i])
            start += sizes[i]
        self.sink = LogVectorOutput(mux.get_output_port(0), builder, period)
        self.sink.set_name("signal_log")

    def collect(self, context: Context) -> dict[str, np.ndarray]:
        """{name: samples x size} for every signal, plus their common time base `t`."""
        log = self.sink.FindLog(context)
        data = log.data()  # channels x samples
        out = {name: data[s].T.copy() for name, s in self.slices.items()}
        out["t"] = log.sample_times().copy()
        return out

    def clear(self, context: Context) -> None:
        self.sink.FindMutableLog(context).Clear()
