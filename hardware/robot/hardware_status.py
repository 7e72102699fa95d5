"""RobotHardware's Context layout beside the system: the counters, the period histogram's bins, the
abstract state `Status`, and the per-bus batching of a tick's frames (used by the start-up and
shutdown sequences too)."""

from __future__ import annotations

import dataclasses

import can

from hybrid_drake.hardware.protocols.can_io import send_batch
from hybrid_drake.hardware.robot.drives import Frame
from hybrid_drake.hardware.robot.safety import Fault, Mode

COUNTERS = ("ticks", "frames_sent", "frames_received", "malformed", "limit_clamps", "protocol_clamps",
            "send_errors", "deadline_misses", "consecutive_late", "started_late", "overruns", "imu_samples",
            "period_n", "period_sum", "period_sumsq", "period_max", "tick_n", "tick_span_max", "tick_cpu_max")
C = {name: i for i, name in enumerate(COUNTERS)}
AXIS_ERROR_NAMES = {0x800: "watchdog timer expired", 0x4000: "estop requested"}  # ODrive 0.5 AxisError bits
HIST_BIN = 1e-5  # s, loop-period histogram bin
HIST_BINS = 2000  # up to 20 ms; the last bin holds everything longer


@dataclasses.dataclass
class Status:
    """The abstract state: mode and what happened (small, copied each tick)."""

    mode: Mode = Mode.OFF
    faults: list[Fault] = dataclasses.field(default_factory=list)
    shutdown_at: float = float("inf")
    # The loop's schedule: tick t's slot is wall_start + (t - t_start) / rate on the loop clock.
    # Set at the first tick; moved on by the whole periods a late tick drops (safety.skipped_periods).
    wall_start: float | None = None
    t_start: float = 0.0
    last_wall: float | None = None
    wheel_gains_damped: bool = False
    estop: bool = False  # latched by the e-stop input; only a restart clears it
    estop_sent: bool = False  # the ODrives' own Estop went out
    wheel_kd_sent: tuple[float, ...] = ()  # the ODrives' velocity gains last sent (joint side)
    cpu_start: float = 0.0  # thread CPU time at this period's tick (the tick's own measurement)

    def __deepcopy__(self, memo) -> Status:
        # Drake copies the abstract state twice per unrestricted update: a shallow copy of the
        # fields (all immutable but the list of Faults, themselves immutable) is the deep copy.
        new = Status.__new__(Status)
        new.__dict__.update(self.__dict__)
        new.faults = list(self.faults)
        return new

    def fault(self, t: float, block: str, cause: str) -> None:
        self.faults.append(Fault(t, block, cause))


def send_frames(buses: dict[str, can.BusABC], frames: list[Frame]) -> tuple[int, int]:
    """Sends frames, a batch per bus in their order (can_io); returns (sent, failed)."""
    per_bus: dict[str, list[tuple[int, bytes]]] = {}
    for bus, arb, data in frames:
        per_bus.setdefault(bus, []).append((arb, data))
    sent = failed = 0
    for bus, batch in per_bus.items():
        s, f = send_batch(buses[bus], batch)
        sent, failed = sent + s, failed + f
    return sent, failed
