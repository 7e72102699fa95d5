"""Inputs of a diagram being built, connected straight to every block that reads them.

The controller diagram used to bring each sensor in through a PassThrough (a "sensor bus"), so a
block could be wired to `sensors[name]` like to any output port. Drake's per-step work (time
propagation, cache invalidation, next update times) grows with the number of systems: 17 extra
PassThroughs cost about 73 ms of CPU per simulated second of trot_while_driving (~1.1 us a system
and step at ~3750 steps a second), and each of the hardware loop's ~9 steps a tick pays it too.
An `InputBus` records the consumers instead and exports each input once, in a fixed order, at
`export`; `connect` wires an output port or a bus signal alike.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import PassThrough


@dataclass(frozen=True)
class BusSignal:
    """One input of an InputBus, used where an OutputPort would be."""

    bus: InputBus
    name: str


class InputBus:
    """Diagram inputs `sizes` (name -> size), exported in that order by `export`."""

    def __init__(self, sizes: dict[str, int]) -> None:
        self.sizes = dict(sizes)
        self._consumers: dict[str, list[InputPort]] = {name: [] for name in sizes}
        self._exported = False

    def signals(self) -> dict[str, BusSignal]:
        return {name: BusSignal(self, name) for name in self.sizes}

    def add_consumer(self, name: str, port: InputPort) -> None:
        if self._exported:
            raise RuntimeError(f"input {name!r}: connected after the bus was exported")
        self._consumers[name].append(port)

    def export(self, builder: DiagramBuilder) -> None:
        """Exports every input as a diagram input port; one nobody reads still gets its port, on a
        PassThrough, so the port set never depends on which blocks are built."""
        for name, size in self.sizes.items():
            ports = self._consumers[name]
            if not ports:
                ports = [builder.AddNamedSystem(f"unread_{name}", PassThrough(size)).get_input_port()]
            builder.ExportInput(ports[0], name)
            for port in ports[1:]:
                builder.ConnectInput(name, port)
        self._exported = True


def connect(builder: DiagramBuilder, source: OutputPort | BusSignal, port: InputPort) -> None:
    """builder.Connect for an output port; for a bus signal, `port` reads that diagram input."""
    if isinstance(source, BusSignal):
        source.bus.add_consumer(source.name, port)
    else:
        builder.Connect(source, port)
