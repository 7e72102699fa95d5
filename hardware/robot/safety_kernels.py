"""RobotHardware's per-tick safety arithmetic compiled (hybrid_drake/model/jit.py): the limited joint
command and the early outs of the watchdog and the measured limits. Each is the same arithmetic as
safety.py's numpy functions (tests/test_hardware_frame_kernels.py checks them against those); when
anything is wrong (a non-finite value, a silent drive, a joint outside its limits) the kernels only
say so, and the caller runs safety.py's functions, which name what is wrong."""

from __future__ import annotations

import numpy as np

from hybrid_drake.model.jit import kernel, warm_up

NOT_FINITE = -1  # limited_command: a non-finite value; the caller damps (safety.nonfinite_fields)


@kernel
def limited_command(desired: np.ndarray, ff: np.ndarray, gains: np.ndarray, has_gains: bool, q_meas: np.ndarray,
                    is_wheel: np.ndarray, max_error: float, kp_cfg: np.ndarray, kd_cfg: np.ndarray,
                    lo: np.ndarray, hi: np.ndarray, out: np.ndarray) -> int:
    """The command RobotHardware sends, into `out` (5, 16: q, v, tau, kp, kd), and how many values
    were changed; NOT_FINITE (out untouched) if any of desired (32), ff (16), the gains (32, if
    `has_gains`) or a position set-point after the tracking clamp is not finite.
    Legs' positions within `max_error` of the measured ones, wheels' as they are (velocity mode);
    gains the behaviour's (the wheels' kp 0) or the config's; then every value within [lo, hi]
    (JointLimits.command_bounds): safety.limit_command of RobotHardware's former numpy form."""
    n = 16
    for i in range(2 * n):
        if not np.isfinite(desired[i]):
            return NOT_FINITE
    for i in range(n):
        if not np.isfinite(ff[i]):
            return NOT_FINITE
    if has_gains:
        for i in range(2 * n):
            if not np.isfinite(gains[i]):
                return NOT_FINITE
    changed = 0
    for i in range(n):  # the tracking clamp: a non-finite measurement is the caller's to judge
        q = desired[i]
        if is_wheel[i] < 0.5:
            if not np.isfinite(q_meas[i]):
                return NOT_FINITE
            q = max(q_meas[i] - max_error, min(q_meas[i] + max_error, q))
            changed += q != desired[i]
        out[0, i] = q
    for i in range(n):
        out[1, i] = desired[n + i]
        out[2, i] = ff[i]
        if has_gains:
            out[3, i] = 0.0 if is_wheel[i] >= 0.5 else gains[i]
            out[4, i] = gains[n + i]
        else:
            out[3, i] = kp_cfg[i]
            out[4, i] = kd_cfg[i]
    for r in range(5):
        for i in range(n):
            x = out[r, i]
            y = lo[r, i] if x < lo[r, i] else (hi[r, i] if x > hi[r, i] else x)
            changed += y != x
            out[r, i] = y
    return changed


@kernel
def anything_wrong(t: float, heard: np.ndarray, motor_timeout: float, imu_timeout: float, q: np.ndarray,
                   v: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray, pos_margin: float,
                   v_limit: np.ndarray) -> bool:
    """Whether the watchdog or the measured limits have anything to say this tick: a drive silent for
    longer than `motor_timeout` (heard: the 16 drives, then the IMU, -inf never heard), the IMU for
    longer than `imu_timeout`, a joint outside [q_lower - margin, q_upper + margin] or faster than
    `v_limit` (velocity margin times v_max). A NaN measurement answers True: the caller's numpy
    functions then decide, as they did before this early out existed."""
    m = heard.shape[0] - 1
    for i in range(m):
        if t - heard[i] > motor_timeout:
            return True
    if t - heard[m] > imu_timeout:
        return True
    for i in range(q.shape[0]):
        if not (q[i] >= q_lower[i] - pos_margin and q[i] <= q_upper[i] + pos_margin):
            return True
        if not abs(v[i]) <= v_limit[i]:
            return True
    return False


def warm_up_safety(v_limit: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Both kernels once, with the array kinds RobotHardware's tick passes (input ports' values and
    state are writeable float64 arrays), so that compiling or loading never lands in a tick."""
    z16, z32 = np.zeros(16), np.zeros(32)
    warm_up((limited_command, (z32, z16, z32, True, z16, z16, 0.1, z16, z16, lo, hi, np.zeros((5, 16)))),
            (anything_wrong, (0.0, np.zeros(17), 0.02, 0.02, z16, z16, z16, z16, 0.1, v_limit)))
