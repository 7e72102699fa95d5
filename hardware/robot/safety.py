"""Safety logic of the robot side, as plain data and functions (no Drake, no bus).

- `JointLimits`: per-joint position/velocity/torque limits (URDF, tightened by the yaml)
  and the allowed gains, as the bounds of a limited command (`command_bounds`), which
  safety_kernels.limited_command applies before a command is packed.
- The words for what safety_kernels' flags and codes say is wrong (`nonfinite_fields`,
  `measured_limit_causes`, `silent_names`).
- `DeadlineMonitor`-style counting as a pure function (`deadline_step`).
- `Fault` and `Mode`: what went wrong when, and the mode the drives are in.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from hybrid_drake.config.controller_config import JointGains, load_controller_config
from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.robot.drives import Drives
from hybrid_drake.hardware.robot.safety_kernels import COMMAND_FIELDS, POSITION_OUTSIDE, SPEED_OUTSIDE


class Mode(IntEnum):
    """Operating mode of the drives, one for the whole robot."""

    OFF = 0  # not in motor mode (before start-up, after shutdown)
    RUN = 1  # controller commands pass, limited
    DAMPING = 2  # a fault latched: every joint kp = 0, kd = damping, no feed-forward
    SHUTDOWN = 3  # damping until the shutdown time, then exit motor mode -> OFF


@dataclass(frozen=True)
class Fault:
    t: float  # s, simulator (loop) time
    block: str  # "RobotHardware", or the drive/IMU concerned
    cause: str

    def as_dict(self) -> dict:
        return {"t": round(self.t, 6), "block": self.block, "cause": self.cause}


def check_against_model(cfg: HardwareConfig, path: str | Path, joint_names: list[str],
                        wheel_joints: list[str]) -> None:
    """The joints list must be the model's 16 joints in order, wheels on ODrives."""
    names = [j.joint for j in cfg.joints]
    if names != joint_names:
        raise ConfigError(path, "joints", f"must list the joints in this order: {', '.join(joint_names)}")
    for i, j in enumerate(cfg.joints):
        want = "odrive" if j.joint in wheel_joints else "mini_cheetah"
        if j.driver != want:
            raise ConfigError(path, f"joints[{i}].driver", f"{j.joint} is driven by {want}")


@dataclass(frozen=True)
class JointLimits:
    """Joint-side limits, arrays of 16 in `RobotModel.joint_names` order."""

    names: tuple[str, ...]
    q_lower: np.ndarray  # rad (-inf for wheels)
    q_upper: np.ndarray
    v_max: np.ndarray  # rad/s
    tau_max: np.ndarray  # N m
    kp: np.ndarray  # the controller config's joint gains: a command carries these or less
    kd: np.ndarray
    damping_kd: np.ndarray

    @functools.cached_property
    def command_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), (5, 16): the bounds of a limited command's COMMAND_FIELDS (safety_kernels)."""
        z = np.zeros(16)
        return (np.array([self.q_lower, -self.v_max, -self.tau_max, z, z]),
                np.array([self.q_upper, self.v_max, self.tau_max, self.kp, np.maximum(self.kd, self.damping_kd)]))

    @classmethod
    def from_config(cls, cfg: HardwareConfig, robot, source: str = "<config>",
                    gains: JointGains | None = None) -> JointLimits:
        """Limits of `robot` (a RobotModel) tightened by `cfg`; ConfigError if `cfg` widens one.
        The gains are `gains`, by default the robot's controller config (controller.yaml)."""
        if gains is None:
            gains = load_controller_config(robot.name).gains
        check_against_model(cfg, source, robot.joint_names, robot.wheel_joint_names)
        lo_leg, hi_leg = robot.leg_position_limits
        lo, hi = np.full(16, -np.inf), np.full(16, np.inf)
        leg_idx = [i for i, n in enumerate(robot.joint_names) if n not in robot.wheel_joint_names]
        lo[leg_idx], hi[leg_idx] = lo_leg.ravel(), hi_leg.ravel()
        v_max, tau_max = robot.velocity_limits.copy(), robot.effort_limits.copy()
        for i, j in enumerate(cfg.joints):
            key = f"joints[{i}]"
            if j.position_limits is not None:
                if j.position_limits[0] < lo[i] or j.position_limits[1] > hi[i]:
                    raise ConfigError(source, f"{key}.position_limits",
                                      f"must lie within the URDF's [{lo[i]}, {hi[i]}]")
                lo[i], hi[i] = j.position_limits
            for attr, arr, name in (("velocity_limit", v_max, "velocity"), ("torque_limit", tau_max, "effort")):
                v = getattr(j, attr)
                if v is not None:
                    if v > arr[i]:
                        raise ConfigError(source, f"{key}.{attr}", f"must not exceed the URDF's {name} {arr[i]}")
                    arr[i] = v
        s = cfg.safety
        wheel = np.array([j.driver == "odrive" for j in cfg.joints])
        damping = np.where(wheel, s.wheel_damping_kd, s.damping_kd)
        kp, kd = gains.per_joint(len(robot.legs))
        lim = cls(tuple(robot.joint_names), lo, hi, v_max, tau_max, np.array(kp), np.array(kd), damping)
        # A limited command must fit the drives' field ranges, or the protocol would clamp it again.
        bad = Drives(cfg).check_ranges(lo, hi, v_max, tau_max, lim.kp, np.maximum(lim.kd, damping))
        if bad:
            raise ConfigError(source, "motor_ranges", f"{bad[0]}; widen the range or tighten the joint's limit")
        return lim


def nonfinite_fields(names: list[str] | tuple[str, ...], mask: np.ndarray, values: np.ndarray) -> list[str]:
    """'<joint> <field>=<value>' for every value safety_kernels.limited_command's NOT_FINITE `mask`
    (5, 16: COMMAND_FIELDS) marks; `values` (5, 16) the command as it came, field by field."""
    return [f"{names[i]} {COMMAND_FIELDS[r]}={values[r, i]}" for r, i in np.argwhere(mask != 0.0)]


def damping_command(lim: JointLimits, q_meas: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every joint in damping: zero stiffness and feed-forward, zero desired velocity."""
    q = np.clip(np.nan_to_num(q_meas), np.where(np.isfinite(lim.q_lower), lim.q_lower, -1e9),
                np.where(np.isfinite(lim.q_upper), lim.q_upper, 1e9))
    z = np.zeros(16)
    return q, z, z.copy(), z.copy(), lim.damping_kd.copy()


def deadline_step(lateness: float, period: float, slack: float, consecutive: int) -> tuple[int, int]:
    """(missed slots, new consecutive-late count) for a tick starting `lateness` s after its slot
    (`period`: a slot's length on the same clock). A tick more than `slack` periods late has missed
    floor(lateness / period) slots, at least one; the loop drops them (`skipped_periods`) rather
    than running them back to back, as a timer-driven loop does (a timerfd read returns the
    expirations missed, the next tick waits for the next one). An on-time start leaves the count:
    whether the streak ends is the tick's own end's to say (an overrun keeps it going)."""
    if not lateness > slack * period:
        return 0, consecutive
    missed = max(1, int(lateness // period))
    return missed, consecutive + missed


def skipped_periods(lateness: float, period: float) -> int:
    """Whole periods a tick `lateness` s late drops from the loop's schedule (0 when it is less
    than a period late: it starts at once and the schedule stands)."""
    return max(0, int(lateness // period))


def silent_names(names: list[str], silent: np.ndarray) -> list[str]:
    """The names of the drives and the IMU safety_kernels.fault_flags flags as silent."""
    return [n for n, flag in zip(names, silent, strict=True) if flag]


def measured_limit_causes(lim: JointLimits, outside: np.ndarray, q: np.ndarray, v: np.ndarray,
                          vel_margin: float) -> list[str]:
    """Causes for the joints safety_kernels.fault_flags found measured outside their limits."""
    out = []
    for i in np.flatnonzero(outside):
        name = lim.names[i]
        if outside[i] == POSITION_OUTSIDE:
            out.append(f"{name} at {q[i]:.3f} rad, outside [{lim.q_lower[i]:.2f}, {lim.q_upper[i]:.2f}]")
        elif outside[i] == SPEED_OUTSIDE:
            out.append(f"{name} at {v[i]:.1f} rad/s, above {vel_margin} x {lim.v_max[i]:.1f}")
    return out


def within_limits(lim: JointLimits, i: int, q: float, v: float, tau: float, kp: float, kd: float,
                  tol: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)) -> list[str]:
    """What a (decoded) command to joint i violates of `command_bounds`, within per-field
    tolerances (one LSB), as '<field> <value>'; a NaN violates every bound."""
    lo, hi = lim.command_bounds
    return [f"{COMMAND_FIELDS[r]} {x}" for r, x in enumerate((q, v, tau, kp, kd))
            if not lo[r, i] - tol[r] <= x <= hi[r, i] + tol[r]]
