"""Phase-locked loop that turns quantised encoder counts into position and velocity.

The ODrive wheel drivers estimate velocity this way; the simulated wheel encoders use the
same loop so the controller sees what it would see on the robot.
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.model.jit import kernel


@kernel
def pll_step(pos: np.ndarray, vel: np.ndarray, measured: np.ndarray, bandwidth: float, dt: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """One PLL step: gains kp = 2 bw, ki = kp^2 / 4 (critically damped). Returns (pos, vel)."""
    kp = 2.0 * bandwidth
    ki = 0.25 * kp * kp
    pos = pos + dt * vel
    err = measured - pos
    return pos + dt * kp * err, vel + dt * ki * err
