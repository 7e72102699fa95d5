"""The CAN buses between the controller process and a virtual robot in its own process.

On the robot the host's CAN controllers never hand it its own frames. python-can's
`udp_multicast` interface (msgpack over UDP multicast, no privileges) loops every frame back to
every socket on the host, the sender's included, so each direction of a bus gets its own UDP
port: host -> drives on `base_port + 2 k`, drives -> host on `base_port + 2 k + 1` (k the bus's
index in the config). Each side listens only to the other's port, as on a real bus; a sniffer
listens to both. With `interface: socketcan` (a `vcan` device per bus, where the kernel has them)
the kernel's own bus semantics do the same.

Batches (issue 15): a multicast datagram costs 6-40 us of kernel time, several times a frame's
own work, and that is an artefact of the emulation (a socketcan write on the robot is a few us).
`send_batch` puts the frames one side sends to one bus in one period into one datagram: a msgpack
array of python-can's own message maps (`pack_message`); a single frame stays exactly python-can's
datagram. `recv_batch` reads every pending datagram without select or a can.Message per frame.
`recv`/`send` (can.Message) stay for everyone else and understand batches.

Loopback (issue 15): python-can joins the group on the default interface, so every datagram
also went out on the host's network interface (17 us a frame sent and received, measured here,
and the robot's traffic on the LAN). Each receiving socket also joins the group on `lo` and each
sending socket sends through it (IP_MULTICAST_IF): 7 us, and nothing leaves the host. A stock
python-can node on the default interface still reaches our receivers.

`LinkSpec` is everything both processes need to open their ends (picklable, small).
"""

from __future__ import annotations

import os
import random
import select
import socket
from collections import deque
from dataclasses import dataclass, field

import can
import msgpack

from hybrid_drake.hardware.protocols.can_io import RxFrame

# python-can's receive buffer: a longer datagram is cut there and all its frames are lost (a
# robot catching up after a lag of ~15 ms answered more than 21 frames to a bus in one step,
# which arrived as one unreadable frame and then silent drives). A batch goes out in datagrams of
# at most this size, so any python-can receiver reads them; ours reads with room to spare.
MAX_DATAGRAM = 4096
RECV_BUFFER = 65535  # the largest UDP datagram
_PACKER = msgpack.Packer(use_bin_type=True)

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
    Has the `recv`/`send`/`shutdown` of a python-can bus, which is all the callers use, and the
    batched `recv_batch`/`send_batch` of can_io."""

    def __init__(self, rx: can.BusABC, tx: can.BusABC | None, dest: tuple[str, int] | None = None):
        self._rx, self._tx = rx, tx
        self._pending: deque[RxFrame] = deque()
        # udp_multicast: our own handles on python-can's sockets (dup'ed: python-can keeps its own)
        self._rx_sock = self._tx_sock = None
        if dest is not None:
            self._rx_sock = socket.socket(fileno=os.dup(rx.fileno()))
            self._rx_sock.setblocking(False)
            lo = socket.inet_aton("127.0.0.1")
            self._rx_sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(dest[0]) + lo)
            if tx is not None:
                self._tx_sock = socket.socket(fileno=os.dup(tx.fileno()))
                self._tx_sock.setblocking(False)
                self._tx_sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, lo)
        self._dest = dest

    def recv_batch(self) -> list[RxFrame]:
        """Every frame pending, without blocking."""
        if self._rx_sock is None:
            out = list(self._pending)
            self._pending.clear()
            while (msg := self._rx.recv(0.0)) is not None:
                out.append((msg.arbitration_id, bytes(msg.data), msg.is_remote_frame,
                            msg.is_extended_id or msg.is_error_frame or msg.is_fd))
            return out
        out = list(self._pending)
        self._pending.clear()
        try:
            while True:
                _unpack_into(self._rx_sock.recv(RECV_BUFFER), out)
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:  # closed
            pass
        return out

    def send_batch(self, frames: list[tuple[int, bytes]], timeout: float | None = None) -> None:
        """All `frames` (id, data; standard ids), in as few datagrams of at most MAX_DATAGRAM
        bytes as they fit (`datagrams`; socketcan: one write each).
        A full send buffer waits up to `timeout` (None: until it drains; 0: CanOperationError at
        once, as python-can's send with timeout 0 does)."""
        if not frames:
            return
        if self._tx_sock is None:
            for arb, data in frames:
                (self._tx or self._rx).send(can.Message(arbitration_id=arb, data=data, is_extended_id=False), timeout)
            return
        packed = [_PACKER.pack(_message_map(arb, data)) for arb, data in frames]  # no can.Message per frame
        for blob in datagrams(packed):
            try:
                try:
                    self._tx_sock.sendto(blob, self._dest)
                except BlockingIOError:
                    if timeout == 0.0 or not select.select([], [self._tx_sock], [], timeout)[1]:
                        raise
                    self._tx_sock.sendto(blob, self._dest)
            except OSError as err:
                raise can.CanOperationError(f"failed to send via socket: {err}") from err

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._rx_sock is None and not self._pending:
            return self._rx.recv(timeout)
        if not self._pending:
            if timeout != 0.0 and self._rx_sock is not None:
                select.select([self._rx_sock], [], [], timeout)
            self._pending.extend(self.recv_batch())
        if not self._pending:
            return None
        arb, data, remote, bad = self._pending.popleft()
        return can.Message(arbitration_id=arb, data=data, is_remote_frame=remote, is_extended_id=False,
                           is_error_frame=bad, check=False)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._tx_sock is not None and not (msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame):
            self.send_batch([(msg.arbitration_id, bytes(msg.data))], timeout)
        else:
            (self._tx or self._rx).send(msg, timeout)

    def shutdown(self) -> None:
        for sock in (self._rx_sock, self._tx_sock):
            if sock is not None:
                sock.close()
        self._rx.shutdown()
        if self._tx is not None:
            self._tx.shutdown()


def _message_map(arb: int, data: bytes) -> dict:
    """python-can's `pack_message` map of a standard data frame, without a can.Message (the same
    keys, order and types, so the same bytes: tests/test_hardware_process.py checks)."""
    return {"timestamp": 0.0, "arbitration_id": arb, "is_extended_id": False, "is_remote_frame": False,
            "is_error_frame": False, "channel": None, "dlc": len(data),
            "data": data if isinstance(data, bytes | bytearray) else bytes(data), "is_fd": False,
            "bitrate_switch": False, "error_state_indicator": False}


def datagrams(packed: list[bytes], limit: int = MAX_DATAGRAM) -> list[bytes]:
    """Packed message maps in order, as few datagrams of at most `limit` bytes as fit (a msgpack
    array of maps, or a single map alone, as python-can's receiver reads them)."""
    out, chunk, size = [], [], 5  # 5: the longest array header
    for m in packed:
        if chunk and size + len(m) > limit:
            out.append(_datagram(chunk))
            chunk, size = [], 5
        chunk.append(m)
        size += len(m)
    if chunk:
        out.append(_datagram(chunk))
    return out


def _datagram(chunk: list[bytes]) -> bytes:
    return chunk[0] if len(chunk) == 1 else _PACKER.pack_array_header(len(chunk)) + b"".join(chunk)


def _unpack_into(datagram: bytes, out: list[RxFrame]) -> None:
    """python-can's message map(s) of one datagram as RxFrames (a frame we cannot read: flagged bad)."""
    try:
        obj = msgpack.unpackb(datagram, raw=False)
    except Exception:  # noqa: BLE001 (msgpack raises several types): garbage on the link
        out.append((-1, b"", False, True))
        return
    for m in obj if isinstance(obj, list) else (obj,):
        try:
            out.append((m["arbitration_id"], bytes(m["data"]), m["is_remote_frame"],
                        m["is_extended_id"] or m["is_error_frame"] or m["is_fd"]))
        except (KeyError, TypeError):
            out.append((-1, b"", False, True))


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
                out[name] = LinkBus(_udp(spec, up), _udp(spec, down), (spec.group, down))
            elif side == "robot":
                out[name] = LinkBus(_udp(spec, down), _udp(spec, up), (spec.group, up))
            else:
                out[name] = _Both(LinkBus(_udp(spec, down), None, (spec.group, down)),
                                  LinkBus(_udp(spec, up), None, (spec.group, up)))
    except BaseException:
        for b in out.values():
            b.shutdown()
        raise
    return out


class _Both:
    """A listener on both directions of a bus (tests: every frame anyone sent)."""

    def __init__(self, down: LinkBus, up: LinkBus):
        self._down, self._up = down, up

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self._down.recv(0.0) or self._up.recv(timeout)

    def recv_batch(self) -> list[RxFrame]:
        return self._down.recv_batch() + self._up.recv_batch()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("a sniffer does not send")

    def send_batch(self, frames: list[tuple[int, bytes]], timeout: float | None = None) -> None:
        raise can.CanOperationError("a sniffer does not send")

    def shutdown(self) -> None:
        self._down.shutdown()
        self._up.shutdown()
