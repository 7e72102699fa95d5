"""RobotHardware's per-tick safety arithmetic, compiled (hybrid_drake/model/jit.py): the one
implementation of each limit. `limited_command` is the command the drives get; `fault_flags` says
which drives are silent and which joints are measured outside their limits. When anything is
wrong the kernels say what and where (a code, flags); safety.py's functions turn that into words."""

from __future__ import annotations

import numpy as np

from hybrid_drake.model.jit import kernel, warm_up

N = 16  # joints, RobotModel.joint_names order
# Rows of a limited command (and of JointLimits.command_bounds).
COMMAND_FIELDS = ("position", "velocity", "torque", "kp", "kd")
Q, V, TAU, KP, KD = range(len(COMMAND_FIELDS))
# limited_command's codes other than a count of changed values:
NOT_FINITE = -1  # a command value is not finite: `out` marks which (1.0), the caller damps
MEASUREMENT_NOT_FINITE = -2  # a leg's measured position is not finite: no tracking clamp (out untouched)
# fault_flags' `outside` codes per joint (a position outside its limits is named before a speed).
INSIDE, POSITION_OUTSIDE, SPEED_OUTSIDE = 0, 1, 2


@kernel
def limited_command(desired: np.ndarray, ff: np.ndarray, gains: np.ndarray, has_gains: bool, q_meas: np.ndarray,
                    is_wheel: np.ndarray, max_error: float, kp_cfg: np.ndarray, kd_cfg: np.ndarray,
                    lo: np.ndarray, hi: np.ndarray, out: np.ndarray) -> int:
    """The command RobotHardware sends, into `out` (5, 16: COMMAND_FIELDS), and how many values were
    changed (a leg's position can count twice: the tracking clamp, then its limits).

    Legs' positions within `max_error` of the measured ones, wheels' as they are (velocity mode);
    gains the behaviour's (`has_gains`; the wheels' kp 0, whatever it was) or the config's; then
    every value within [lo, hi] (JointLimits.command_bounds). A non-finite desired position,
    velocity, feed-forward or used gain: NOT_FINITE, with `out` the mask of those values (clamping
    NaN would turn it into a limit-edge command). A leg's non-finite measured position:
    MEASUREMENT_NOT_FINITE."""
    finite = True
    for i in range(N):
        finite = finite and np.isfinite(desired[i]) and np.isfinite(desired[N + i]) and np.isfinite(ff[i])
        if has_gains:
            finite = finite and np.isfinite(gains[N + i]) and (is_wheel[i] >= 0.5 or np.isfinite(gains[i]))
    if not finite:
        for i in range(N):
            out[Q, i] = not np.isfinite(desired[i])
            out[V, i] = not np.isfinite(desired[N + i])
            out[TAU, i] = not np.isfinite(ff[i])
            out[KP, i] = has_gains and is_wheel[i] < 0.5 and not np.isfinite(gains[i])
            out[KD, i] = has_gains and not np.isfinite(gains[N + i])
        return NOT_FINITE
    for i in range(N):
        if is_wheel[i] < 0.5 and not np.isfinite(q_meas[i]):
            return MEASUREMENT_NOT_FINITE
    changed = 0
    for i in range(N):  # the tracking clamp
        q = desired[i]
        if is_wheel[i] < 0.5:
            q = max(q_meas[i] - max_error, min(q_meas[i] + max_error, q))
            changed += q != desired[i]
        out[Q, i] = q
    for i in range(N):
        out[V, i] = desired[N + i]
        out[TAU, i] = ff[i]
        if has_gains:
            out[KP, i] = 0.0 if is_wheel[i] >= 0.5 else gains[i]
            out[KD, i] = gains[N + i]
        else:
            out[KP, i] = kp_cfg[i]
            out[KD, i] = kd_cfg[i]
    for r in range(len(COMMAND_FIELDS)):
        for i in range(N):
            x = out[r, i]
            y = lo[r, i] if x < lo[r, i] else (hi[r, i] if x > hi[r, i] else x)
            changed += y != x
            out[r, i] = y
    return changed


@kernel
def fault_flags(t: float, heard: np.ndarray, motor_timeout: float, imu_timeout: float, q: np.ndarray,
                v: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray, pos_margin: float, v_limit: np.ndarray,
                silent: np.ndarray, outside: np.ndarray) -> bool:
    """The watchdog and the measured limits: whether either has anything to say this tick.

    silent (17): 1.0 for a drive heard last more than `motor_timeout` s ago (heard: the 16 drives,
    then the IMU; -inf never heard), and for the IMU beyond `imu_timeout`. outside (16): per joint
    POSITION_OUTSIDE below q_lower - margin or above q_upper + margin, else SPEED_OUTSIDE faster than
    `v_limit` (velocity margin times v_max), else INSIDE. A NaN measurement is neither."""
    m = heard.shape[0] - 1
    anything = False
    for i in range(m + 1):
        late = t - heard[i] > (motor_timeout if i < m else imu_timeout)
        silent[i] = late
        anything = anything or late
    for i in range(q.shape[0]):
        code = INSIDE
        if q[i] < q_lower[i] - pos_margin or q[i] > q_upper[i] + pos_margin:
            code = POSITION_OUTSIDE
        elif abs(v[i]) > v_limit[i]:
            code = SPEED_OUTSIDE
        outside[i] = code
        anything = anything or code != INSIDE
    return anything


def warm_up_safety(v_limit: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Both kernels once, with the array kinds RobotHardware's tick passes (input ports' values and
    state are writeable float64 arrays), so that compiling or loading never lands in a tick."""
    z16, z32 = np.zeros(N), np.zeros(2 * N)
    warm_up((limited_command, (z32, z16, z32, True, z16, z16, 0.1, z16, z16, lo, hi, np.zeros((5, N)))),
            (fault_flags, (0.0, np.zeros(N + 1), 0.02, 0.02, z16, z16, z16, z16, 0.1, v_limit, np.zeros(N + 1),
                           np.zeros(N))))
