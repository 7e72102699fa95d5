"""Why a hardware run stops, and SIGINT/SIGTERM as requests rather than exceptions.

A signal that raises an exception can land anywhere: between two exit frames, inside the
simulated robot's step, in a `finally`. So during a run the first SIGINT or SIGTERM only
sets a flag that the loop polls every tick (it stops within one tick and shuts down); a
second one while the loop still runs raises KeyboardInterrupt (the loop may be hung); any
signal during shutdown asks it to hurry (the drives' own stop at once) and never raises.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import can

from hybrid_drake.config.exit_codes import EXIT_FAULT, EXIT_INTERNAL, EXIT_SIGNAL_BASE


@dataclass
class StopReason:
    """The one line a run ends with, and the exit code that goes with it."""

    kind: str  # "end", "fault", "signal", "exception", "bus"
    text: str
    exit_code: int
    block: str = ""  # for the faults list, when the stop is itself the fault
    cause: str = ""
    t: float = 0.0

    def as_dict(self) -> dict:
        return {"kind": self.kind, "text": self.text, "exit_code": self.exit_code}

    def fault(self) -> dict:
        return {"t": round(self.t, 6), "block": self.block, "cause": self.cause}


class StopSignals:
    """SIGINT/SIGTERM during a run; `install()` on the main thread only (elsewhere: no-op)."""

    def __init__(self) -> None:
        self.requested: str | None = None  # name of the first signal
        self.signum = 0
        self.hurry = False  # a second signal: skip what is left of the damping
        self.in_shutdown = False

    def _handle(self, signum: int, frame) -> None:
        name = signal.Signals(signum).name
        if self.requested is None:
            self.requested, self.signum = name, signum
            return
        self.hurry = True
        if not self.in_shutdown:
            raise KeyboardInterrupt  # the loop did not stop at the first one: break it

    @contextmanager
    def install(self) -> Iterator[StopSignals]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)


def raising_block(err: BaseException) -> str:
    """Name of the Drake system whose callback raised `err` (the innermost one), else the
    function it was raised in."""
    from pydrake.systems.framework import System

    name = None
    tb = err.__traceback__
    last = None
    while tb is not None:
        owner = tb.tb_frame.f_locals.get("self")
        if isinstance(owner, System):
            name = owner.get_name() or type(owner).__name__
        last = tb
        tb = tb.tb_next
    if name is None and last is not None:
        name = last.tb_frame.f_code.co_name
    return name or "?"


def exception_reason(err: BaseException, t: float) -> StopReason:
    if isinstance(err, KeyboardInterrupt):
        return StopReason("signal", f"Ctrl-C at t={t:.3f} s", EXIT_SIGNAL_BASE + signal.SIGINT,
                          "RobotHardware", "Ctrl-C", t)
    where = raising_block(err)
    msg = str(err).strip().splitlines()[0] if str(err).strip() else ""
    cause = f"{type(err).__name__}" + (f": {msg}" if msg else "")
    text = f"{type(err).__name__} in {where} at t={t:.3f} s" + (f": {msg}" if msg else "")
    if isinstance(err, can.CanError):
        return StopReason("bus", f"bus error: {text}", EXIT_FAULT, where, f"bus error: {cause}", t)
    return StopReason("exception", text, EXIT_INTERNAL, where, cause, t)

