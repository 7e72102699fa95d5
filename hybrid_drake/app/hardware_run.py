"""`hybrid-drake hardware CONFIG.yaml [--bus virtual|virtual-lockstep] [--duration S] [--commands FILE]`:
the checks of what the command line asks for, the run (diagrams/hardware.py run_session), the
printed summary and the exit code.

Exit code: 0 clean, 1 a fault (watchdog, non-finite command, deadlines, e-stop, bus error), 2 bad
input (one line naming the file, the key and what is allowed), 3 an exception in a block, 128 + n
stopped by signal n (130 SIGINT, 143 SIGTERM). Every way out of a run went through damping and out
of motor mode; the summary's last line says why.
"""

from __future__ import annotations

import sys
from pathlib import Path

import can

from hybrid_drake.app.hardware_summary import format_summary
from hybrid_drake.config.exit_codes import EXIT_BAD_INPUT, EXIT_FAULT
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.diagrams.hardware import run_session
from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.loading import load_hardware_config, with_timeline

BUS_MODES = ("virtual", "virtual-lockstep")  # --bus values; none: the robot's own buses
MAX_DURATION_S = 86_400.0  # --duration: a day of loop time at most
MIN_DURATION_S = 0.01  # ... and a few ticks at least


def check_run(cfg: HardwareConfig, path: str | Path, bus: str | None, duration: float | None) -> None:
    """ConfigError unless `cfg` (loaded from `path`) can run on `bus` for `duration` s."""
    if bus is not None and bus not in BUS_MODES:
        raise ConfigError(None, "--bus", f"{bus!r} is not allowed; allowed: {', '.join(BUS_MODES)} "
                                         "(or omit for the robot)")
    if duration is not None and not MIN_DURATION_S <= duration <= MAX_DURATION_S:
        raise ConfigError(None, "--duration", f"must be in [{MIN_DURATION_S:g}, {MAX_DURATION_S:g}] s, got {duration}")
    if bus is None and cfg.imu.driver == "simulated":
        raise ConfigError(path, "imu.driver", "'simulated' needs --bus virtual; on the robot: microstrain_mip")
    if bus is None and cfg.faults:
        raise ConfigError(path, "faults", "injected faults need --bus virtual; on the robot: none")
    if bus == "virtual" and cfg.realtime_rate <= 0.0:
        raise ConfigError(path, "realtime_rate", "0 (unpaced) needs --bus virtual-lockstep: the robot in its own "
                                                 "process runs on its own clock")


def load_run(config_path: str | Path, bus: str | None, duration: float | None,
             commands: str | Path | None = None) -> HardwareConfig:
    """The config of the run the command line asks for, checked (ConfigError on bad input)."""
    cfg = load_hardware_config(config_path)
    if commands is not None:
        cfg = with_timeline(cfg, commands)
    check_run(cfg, config_path, bus, duration)
    return cfg


def run_hardware(config_path: str, bus: str | None, duration: float | None, commands: str | None = None) -> int:
    """The `hardware` command; returns its exit code (the module docstring)."""
    try:
        cfg = load_run(config_path, bus, duration, commands)
        summary = run_session(cfg, bus, duration)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as err:  # the virtual robot's process did not come up
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAULT
    except (can.CanError, OSError, ImportError) as err:
        print(f"error: cannot open the robot's CAN buses or IMU ({config_path}): {err}", file=sys.stderr)
        return EXIT_FAULT
    print(format_summary(summary))
    code = summary["stop"]["exit_code"]
    return code if code or (not summary["faults"] and summary["startup"]["ok"]) else EXIT_FAULT
