"""Frames in and out of a bus a batch at a time (issue 15): the links to the virtual robot
(virtual_link.LinkBus) read and write a whole period's frames at once; any other python-can bus
(socketcan on the robot, python-can's virtual bus in lock-step) gets one recv/send per frame.

A received frame is an `RxFrame` tuple (arbitration id, data, remote, bad), bad meaning an
extended id, an error frame or a CAN FD frame: nothing our drives send.
"""

from __future__ import annotations

import can

RxFrame = tuple[int, bytes, bool, bool]


def recv_batch(bus) -> list[RxFrame]:
    """Every frame pending on `bus`, without blocking."""
    fast = getattr(bus, "recv_batch", None)
    if fast is not None:
        return fast()
    out: list[RxFrame] = []
    while (msg := bus.recv(0.0)) is not None:
        out.append((msg.arbitration_id, bytes(msg.data), msg.is_remote_frame,
                    msg.is_extended_id or msg.is_error_frame or msg.is_fd))
    return out


def send_batch(bus, frames: list[tuple[int, bytes]], timeout: float | None = 0.0) -> tuple[int, int]:
    """Sends (id, data) frames of standard ids, each send waiting at most `timeout` (0, the loop's:
    a full buffer is a failed send, counted; None: block, the emulated drives'); returns (sent,
    failed). A batch that a link could not send counts all its frames failed."""
    fast = getattr(bus, "send_batch", None)
    if fast is not None:
        try:
            fast(frames, timeout)
            return len(frames), 0
        except can.CanError:
            return 0, len(frames)
    sent = failed = 0
    for arb, data in frames:
        try:
            bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False), timeout=timeout)
            sent += 1
        except can.CanError:
            failed += 1
    return sent, failed
