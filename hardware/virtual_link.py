"""The CAN buses between the controller process and a virtual robot in its own process.

On the robot the host's CAN controllers never hand it its own frames. python-can's
`udp_multicast` interface (msgpack over UDP multicast, no privileges) loops every frame back to
every socket on the host, the sender's included, so each direction of a bus gets its own UDP
port: host -> drives on `base_port + 2 k`, drives -> host on `base_port + 2 k + 1` (k the bus's
index in the config). Each side listens only to the other's port, as on a real bus; a sniffer
listens to both. With `interface: socketcan` (a `vcan` device per bus, where the kernel has them)
the kernel's own bus semantics do the same.

`LinkSpec` is everything both processes need to open their ends (picklable, small).
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

import can

PORT_RANGE = (20000, 60000)  # base ports are drawn from here, one per run (parallel runs do not meet)


@dataclass(frozen=True)
class LinkSpec:
    interface: str  # "udp_multicast" or "socketcan"
    buses: tuple[str, ...]  # bus names in config order
    group: str = "239.74.163.2"
    base_port: int = 43000
    vcan: dict[str, str] = field(default_factory=dict)  # socketcan: bus name -> vcan device

    def ports(self, bus: str) -> tuple[int, int]:
        """(host -> drives, drives -> host) UDP ports of `bus`."""
        k = self.buses.index(bus)
        return self.base_port + 2 * k, self.base_port + 2 * k + 1


def new_link_spec(virtual_cfg, buses: list[str]) -> LinkSpec:
    """A spec with a fresh base port (udp_multicast) from the hardware config's `virtual:`."""
    lo, hi = PORT_RANGE
    base = 2 * random.randrange(lo // 2, (hi - 2 * len(buses)) // 2)
    vcan = {b: virtual_cfg.vcan_channels.get(b, f"v{b}") for b in buses}
    return LinkSpec(virtual_cfg.interface, tuple(buses), virtual_cfg.udp_group, base, vcan)


class LinkBus:
    """One side of one bus: receives from one socket, sends on another (see the module docstring).
    Has the `recv`/`send`/`shutdown` of a python-can bus, which is all the callers use."""

    def __init__(self, rx: can.BusABC, tx: can.BusABC | None):
        self._rx, self._tx = rx, tx

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self._rx.recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        (self._tx or self._rx).send(msg, timeout)

    def shutdown(self) -> None:
        self._rx.shutdown()
        if self._tx is not None:
            self._tx.shutdown()


def _udp(spec: LinkSpec, port: int) -> can.BusABC:
    return can.Bus(interface="udp_multicast", channel=spec.group, port=port, fd=False)


def open_side(spec: LinkSpec, side: str) -> dict[str, LinkBus]:
    """The buses of one side ("host", "robot" or "sniffer": every frame of both directions)."""
    out: dict[str, LinkBus] = {}
    try:
        for name in spec.buses:
            if spec.interface == "socketcan":
                out[name] = LinkBus(can.Bus(interface="socketcan", channel=spec.vcan[name]), None)
                continue
            down, up = spec.ports(name)
            if side == "host":
                out[name] = LinkBus(_udp(spec, up), _udp(spec, down))
            elif side == "robot":
                out[name] = LinkBus(_udp(spec, down), _udp(spec, up))
            else:
                out[name] = _Both(_udp(spec, down), _udp(spec, up))
    except BaseException:
        for b in out.values():
            b.shutdown()
        raise
    return out


class _Both(LinkBus):
    """A listener on both directions of a bus (tests: every frame anyone sent)."""

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self._rx.recv(0.0) or self._tx.recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("a sniffer does not send")
