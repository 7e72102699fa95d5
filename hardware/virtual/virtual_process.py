"""The virtual robot in its own process (`--bus virtual`): what the controller would have on the robot.

The child process runs `VirtualRobot` (the Drake plant behind emulated drives) on its own clock,
in real time, and talks to the controller only through its ends of the CAN links
(virtual_link.py) and an IMU byte stream: every sample goes out as the 3DM-GX5's MIP packet
and the host reads it with the robot's own driver (imu.MicrostrainMipImu). A control pipe
carries the ready handshake, fault injection (`silence`, `garbage`), `stop` and the final
summary. If the child dies, the host sees what it would see of dead drives: silence (the
watchdog damps and shuts down). If the host dies, the pipe closes and the child ends.

`VirtualRobotProcess` is the host's handle; `robot_main` is the child.
"""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import time
from multiprocessing.connection import Connection

from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.protocols.imu import ImuSample, SimulatedImu, sample_packet
from hybrid_drake.hardware.virtual.virtual_link import LinkSpec, open_side

# s to wait for the child's "ready": it imports Drake and builds the plant (3-5 s idle, far
# more on a loaded machine); a robot that never comes up is a start-up failure, not a hang.
READY_TIMEOUT = 120.0
STOP_TIMEOUT = 30.0  # s for the child's summary after "stop" (it may have to catch up), then it is killed
STOP_SETTLE = 0.02  # s of robot time the child runs past "now" after "stop": the last frames get handled
MAX_CATCH_UP = 1.0  # s of robot time at most that the child catches up after "stop"
CATCH_UP_STEPS = 5  # plant steps per advance at most, so the pipe is polled every few ms when behind


class StreamedImu(SimulatedImu):
    """Child side: each pushed sample goes out as a MIP packet on the IMU stream (a datagram
    socket, non-blocking: a host that does not read loses packets, as a serial port's overflowing
    buffer does, and never stalls the robot)."""

    def __init__(self, sock: socket.socket):
        super().__init__()
        sock.setblocking(False)
        self._sock = sock
        self.lost = 0

    def push(self, sample: ImuSample) -> None:
        try:
            self._sock.send(sample_packet(sample))
        except BlockingIOError:
            self.lost += 1


class PipeStream:
    """Host side: the IMU stream as a non-blocking `read(n)` (what MicrostrainMipImu reads)."""

    def __init__(self, sock: socket.socket):
        sock.setblocking(False)
        self._sock = sock

    def read(self, size: int) -> bytes:
        out = b""
        try:
            while len(out) < size:
                packet = self._sock.recv(4096)
                if not packet:
                    break
                out += packet
        except (BlockingIOError, OSError):  # nothing more; or the robot is gone (an unplugged IMU)
            pass
        return out

    def close(self) -> None:
        self._sock.close()


def robot_main(cfg: HardwareConfig, spec: LinkSpec, ctrl: Connection, imu_out: socket.socket, rate: float) -> None:
    """The child: build the robot, say ready, run it in real time until told to stop (or the
    host is gone)."""
    from hybrid_drake.hardware.virtual.virtual_robot import VirtualRobot
    from hybrid_drake.model.robot_model import RobotModel

    buses = open_side(spec, "robot")
    imu = StreamedImu(imu_out)
    vrobot = VirtualRobot(cfg, RobotModel.load(cfg.robot), "", buses=buses, imu=imu)
    dt = cfg.virtual.plant.time_step
    scheduler = "normal"
    if cfg.virtual.fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.virtual.fifo_priority))
            scheduler = f"SCHED_FIFO {cfg.virtual.fifo_priority}"
        except OSError as err:
            scheduler = f"normal (SCHED_FIFO {cfg.virtual.fifo_priority} refused: {err.strerror})"
    ctrl.send(("ready", {"time": vrobot.time, "scheduler": scheduler}))
    # The pipe is polled every step: a poll object registered once costs 0.3 us a call,
    # Connection.poll (a selector registered and unregistered each call) 2.6 us.
    pipe = select.poll()
    pipe.register(ctrl.fileno(), select.POLLIN)
    wall0, t0, max_lag, cpu0 = time.perf_counter(), vrobot.time, 0.0, time.process_time()
    try:
        while True:
            if pipe.poll(0):
                msg = ctrl.recv()
                if msg[0] == "stop":  # catch up with the wall clock (a bounded time), so the last frames count
                    now = t0 + (time.perf_counter() - wall0) * rate
                    vrobot.advance_to(min(max(vrobot.time, now), vrobot.time + MAX_CATCH_UP) + msg[1])
                    break
                if msg[0] == "silence":
                    vrobot.silence(msg[1])
                elif msg[0] == "garbage":
                    vrobot.send_garbage(msg[1], msg[2])
            target = t0 + (time.perf_counter() - wall0) * rate
            if target > vrobot.time + 0.5 * dt:
                max_lag = max(max_lag, target - vrobot.time)
                vrobot.advance_to(min(target, vrobot.time + CATCH_UP_STEPS * dt))
            else:
                time.sleep(min(dt, vrobot.time + dt - target) / max(rate, 1e-9))
        ctrl.send(("stopped", {**vrobot.summary(), "scheduler": scheduler, "robot_time_s": round(vrobot.time, 4),
                               "max_lag_ms": round(1e3 * max_lag, 3), "imu_packets_lost": imu.lost,
                               "cpu_s_per_robot_s": round((time.process_time() - cpu0) / max(vrobot.time - t0, 1e-9),
                                                          3)}))
    except (EOFError, BrokenPipeError, OSError):
        pass  # the host is gone
    finally:
        vrobot.close()


class VirtualRobotProcess:
    """The host's handle on the child (see the module docstring)."""

    def __init__(self, cfg: HardwareConfig, spec: LinkSpec, rate: float = 1.0):
        # A fresh interpreter (`python -m` this module), not multiprocessing: no fork of a
        # process running Drake's threads, and no re-import of the caller's __main__.
        self.spec = spec
        ctrl_host, ctrl_child = socket.socketpair()
        imu_host, imu_child = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        fds = (ctrl_child.fileno(), imu_child.fileno())
        module = "hybrid_drake.hardware.virtual.virtual_process"
        self._proc = subprocess.Popen([sys.executable, "-m", module, *map(str, fds)],
                                      pass_fds=fds, stdin=subprocess.DEVNULL,
                                      start_new_session=True)  # the terminal's Ctrl-C is for the host
        ctrl_child.close()
        imu_child.close()
        self._ctrl = Connection(ctrl_host.detach())
        self._ctrl.send((cfg, spec, rate))
        self.imu_stream = PipeStream(imu_host)
        self.final: dict | None = None

    def wait_ready(self, timeout: float = READY_TIMEOUT) -> None:
        """Blocks until the child has built the robot and opened its buses; RuntimeError if it
        died or took longer than `timeout`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self._ctrl.poll(0.05):
                msg = self._ctrl.recv()
                if msg[0] == "ready":
                    return
            if self._proc.poll() is not None:
                raise RuntimeError(f"the virtual robot process died before it was ready "
                                   f"(exit code {self._proc.returncode})")
        self.kill()
        raise RuntimeError(f"the virtual robot process was not ready within {timeout:.0f} s")

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def _send(self, *msg) -> None:
        try:
            self._ctrl.send(msg)
        except (BrokenPipeError, OSError):
            pass  # dead: what it would have done does not matter any more

    def silence(self, name: str) -> None:
        self._send("silence", name)

    def send_garbage(self, bus: str, frames: list[tuple[int, bytes]]) -> None:
        self._send("garbage", bus, frames)

    def kill(self) -> None:
        """SIGKILL (tests: the robot side dies mid-run)."""
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait(STOP_TIMEOUT)

    def stop(self) -> dict:
        """Stops the child; returns its summary (or why there is none)."""
        if self.final is not None:
            return self.final
        if self._proc.poll() is None:
            self._send("stop", STOP_SETTLE)
            deadline = time.monotonic() + STOP_TIMEOUT
            try:
                while time.monotonic() < deadline and self._proc.poll() is None:
                    if self._ctrl.poll(0.05):
                        msg = self._ctrl.recv()
                        if msg[0] == "stopped":
                            self.final = {"process": "separate", **msg[1]}
                            break
            except (EOFError, OSError):
                pass
        self.kill()
        if self.final is None:
            self.final = {"process": "separate", "died": True, "exit_code": self._proc.returncode}
        self._ctrl.close()
        self.imu_stream.close()
        return self.final

    def summary(self) -> dict:
        return self.stop()

    def close(self) -> None:
        self.stop()


def _child(ctrl_fd: int, imu_fd: int) -> None:
    ctrl = Connection(ctrl_fd)
    cfg, spec, rate = ctrl.recv()
    robot_main(cfg, spec, ctrl, socket.socket(fileno=imu_fd), rate)


if __name__ == "__main__":
    from hybrid_drake.hardware.virtual import virtual_process  # the package's module, not this __main__ copy

    virtual_process._child(int(sys.argv[1]), int(sys.argv[2]))
