"""The emulated drives' compiled per-step arithmetic (emulated_drives.py): what the plant's PD
actuators need, the drives' own torque, and the timeouts' early out. Plain functions of arrays,
testable without a Context (tests/test_hardware_frame_kernels.py)."""

from __future__ import annotations

import numpy as np

from hybrid_drake.model.jit import kernel


@kernel
def drive_outputs(q: np.ndarray, v: np.ndarray, active: np.ndarray, q_d: np.ndarray, v_d: np.ndarray,
                  tau_ff: np.ndarray, kp: np.ndarray, kd: np.ndarray, kp_plant: np.ndarray, kd_plant: np.ndarray,
                  desired: np.ndarray, actuation: np.ndarray) -> None:
    """What the plant's fixed-gain PD (kp_plant, kd_plant) needs so that it acts as each drive's PD
    with the gains its frames carried: set-points desired (q then v) and feed-forward actuation; a
    joint without a plant gain gets that term as actuation. Inactive drives: no torque."""
    n = q.shape[0]
    for i in range(n):
        if active[i] < 0.5:
            desired[i], desired[n + i], actuation[i] = q[i], v[i], 0.0
            continue
        extra = tau_ff[i]
        if kp_plant[i] > 0.0:
            desired[i] = q[i] + kp[i] / kp_plant[i] * (q_d[i] - q[i])
        else:
            desired[i] = q[i]
            extra += kp[i] * (q_d[i] - q[i])
        if kd_plant[i] > 0.0:
            desired[n + i] = v[i] + kd[i] / kd_plant[i] * (v_d[i] - v[i])
        else:
            desired[n + i] = v[i]
            extra += kd[i] * (v_d[i] - v[i])
        actuation[i] = extra


@kernel
def drive_torque(q: np.ndarray, v: np.ndarray, active: np.ndarray, is_wheel: np.ndarray, q_d: np.ndarray,
                 v_d: np.ndarray, tau_ff: np.ndarray, kp: np.ndarray, kd: np.ndarray, wheel_kd: np.ndarray,
                 effort: np.ndarray, out: np.ndarray) -> None:
    """Joint torque of each drive's PD with its commanded gains (a wheel: the ODrive's velocity
    gain), saturated at `effort`; an inactive drive: none. The arithmetic in numpy's order."""
    for i in range(q.shape[0]):
        if not active[i]:
            out[i] = 0.0
            continue
        gain = wheel_kd[i] if is_wheel[i] else kd[i]
        tau = kp[i] * (q_d[i] - q[i]) + gain * (v_d[i] - v[i]) + tau_ff[i]
        out[i] = -effort[i] if tau < -effort[i] else (effort[i] if tau > effort[i] else tau)


@kernel
def any_stale(t: float, last_rx: np.ndarray, active: np.ndarray, shortest: float) -> bool:
    """Whether an active drive has heard nothing for longer than `shortest` s (the timeouts' early out)."""
    for i in range(last_rx.shape[0]):
        if active[i] and t - last_rx[i] > shortest:
            return True
    return False
