"""Swing trajectory f_swing (thesis 5.2.3, Figure 5.6) of the driving-stepping behaviour.

All four legs at once: phase phi (4,) in [0, 1], start p1 (4, 3), end p2 (4, 3) (the landing
target before Eq. 5.34's p_planner), swing height z_apex (4,). Returns position, and the first
and second derivatives with respect to the phase (divide by T_swing, T_swing^2 for time).

- xy: cubic splines with zero velocity at both ends that finish at phi = xy_finish < 1 (swing-leg
  retraction): the foot has stopped in xy before it touches down, so an early touch-down does not
  push the wheel along the direction of travel.
- z: two quartics meeting at (phi_apex, z_top) with zero velocity at lift-off, apex and touch-down,
  z_top = max(z_start, z_target) + z_apex. Each is z_from + (z_to - z_from) u_c(s) with
  u_c(s) = (3 + c) s^2 - (2 + 2c) s^3 + c s^4: u(0) = 0, u(1) = 1, u'(0) = u'(1) = 0 leave one free
  parameter c (c = 0 is the cubic); u' = s (1 - s) (6 + 2c - 4 c s) >= 0 for c in [-3, 3].
  u''(0) = 2 (3 + c), u''(1) = 2c - 6: with c > 0 the foot leaves the ground fast (lift_shape)
  and arrives at it slowly (land_shape), as the thesis configures them.
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.config.locomotion_config import FootstepConfig


def quartic(s: np.ndarray, c: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """u_c(s) and its first two derivatives (module docstring)."""
    u = (3.0 + c) * s**2 - (2.0 + 2.0 * c) * s**3 + c * s**4
    du = 2.0 * (3.0 + c) * s - 3.0 * (2.0 + 2.0 * c) * s**2 + 4.0 * c * s**3
    ddu = 2.0 * (3.0 + c) - 6.0 * (2.0 + 2.0 * c) * s + 12.0 * c * s**2
    return u, du, ddu


def _cubic(phi: np.ndarray, end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """3 s^2 - 2 s^3 with s = phi / end, held at 1 after end; derivatives in phi."""
    s = np.clip(phi / end, 0.0, 1.0)
    moving = (phi < end).astype(float)
    return 3.0 * s**2 - 2.0 * s**3, moving * (6.0 * s - 6.0 * s**2) / end, moving * (6.0 - 12.0 * s) / end**2


def swing_target(p2: np.ndarray, cfg: FootstepConfig) -> np.ndarray:
    """Eq. 5.34: p_target = p2 + p_planner."""
    return p2 + np.asarray(cfg.landing_offset)


def _swing_xy(cfg: FootstepConfig, phi: np.ndarray, p1: np.ndarray,
              target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration arrays (L, 3) with xy filled: the cubic from p1 to the
    target, finished at `xy_finish` (both behaviours' swings); z is left for the caller."""
    pos, vel, acc = np.empty_like(p1), np.empty_like(p1), np.empty_like(p1)
    u, du, ddu = _cubic(phi, cfg.xy_finish)
    d_xy = target[:, :2] - p1[:, :2]
    pos[:, :2] = p1[:, :2] + d_xy * u[:, None]
    vel[:, :2] = d_xy * du[:, None]
    acc[:, :2] = d_xy * ddu[:, None]
    return pos, vel, acc


def f_swing(cfg: FootstepConfig, phi: np.ndarray, p1: np.ndarray, p2: np.ndarray,
            z_apex: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f_swing, f' and f'' (each (L, 3), L legs: 4, or 4 per horizon step when batched) at swing
    phase phi (L,) (5.2.3, Eq. 5.34); module docstring."""
    phi = np.clip(np.asarray(phi, dtype=float), 0.0, 1.0)
    target = swing_target(p2, cfg)
    pos, vel, acc = _swing_xy(cfg, phi, p1, target)

    z0, zt = p1[:, 2], target[:, 2]
    z_top = np.maximum(z0, zt) + z_apex
    pa = cfg.phi_apex
    rising = phi < pa
    s = np.where(rising, phi / pa, (phi - pa) / (1.0 - pa))
    # One quartic with the shape of each leg's half (elementwise, so the same numbers as two
    # quartics picked by `rising`, at half the cost).
    u, du, ddu = quartic(s, np.where(rising, cfg.lift_shape, cfg.land_shape))
    h = np.where(rising, z_top - z0, zt - z_top)
    span = np.where(rising, pa, 1.0 - pa)
    pos[:, 2] = np.where(rising, z0, z_top) + h * u
    vel[:, 2] = h * du / span
    acc[:, 2] = h * ddu / span**2
    return pos, vel, acc


def f_swing_jump(cfg: FootstepConfig, phi: np.ndarray, p1: np.ndarray, p2: np.ndarray,
                 p_planner: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f_swing of the driving-jumping behaviour (5.2.3, Figure 5.6 top right): xy as in f_swing (to
    the Eq. 5.23 landing, finished at xy_finish), z one cubic from lift-off to the target over the
    whole swing. Target = p2 + p_planner (Eq. 5.34), p_planner the jump's (JumpConfig.swing_target):
    the wheel pulled up for the most ground clearance in flight."""
    phi = np.clip(np.asarray(phi, dtype=float), 0.0, 1.0)
    target = p2 + np.asarray(p_planner)
    pos, vel, acc = _swing_xy(cfg, phi, p1, target)
    u, du, ddu = _cubic(phi, 1.0)
    d_z = target[:, 2] - p1[:, 2]
    pos[:, 2] = p1[:, 2] + d_z * u
    vel[:, 2] = d_z * du
    acc[:, 2] = d_z * ddu
    return pos, vel, acc
