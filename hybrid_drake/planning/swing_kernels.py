"""The footstep planner's per-leg equations (thesis 5.2) as compiled kernels: the landing offsets
(Eq. 5.23-5.27) and the swing trajectory f_swing (5.2.3, Figure 5.6), with the FootstepConfig packed
once as they read it (`pack_footstep_config`, indexed by `Param`). footstep_kernels.py composes
them into the feet trajectory and command."""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from hybrid_drake.config.locomotion_config import FootstepConfig
from hybrid_drake.model.constants import GRAVITY
from hybrid_drake.model.jit import kernel

# pack_footstep_config's layout: fc[Param.k1] ...
Param = IntEnum("FootstepParam", ["phi_apex", "k1", "k2", "max_offset", "xy_finish", "lift_shape", "land_shape",
                              "landing_offset_x", "landing_offset_y", "landing_offset_z", "reanchor_distance",
                              "landing_from_estimate"], start=0)


def pack_footstep_config(cfg: FootstepConfig) -> np.ndarray:
    """The config as the kernels read it, fc[Param.<name>] (once, in a constructor)."""
    x, y, z = cfg.landing_offset
    values = {"phi_apex": cfg.phi_apex, "k1": cfg.k1, "k2": cfg.k2, "max_offset": cfg.max_offset,
              "xy_finish": cfg.xy_finish, "lift_shape": cfg.lift_shape, "land_shape": cfg.land_shape,
              "landing_offset_x": x, "landing_offset_y": y, "landing_offset_z": z,
              "reanchor_distance": cfg.reanchor_distance,
              "landing_from_estimate": 1.0 if cfg.landing_from_estimate else 0.0}
    return np.array([values[p.name] for p in Param], dtype=float)


@kernel
def _cubic(phi: float, end: float) -> tuple[float, float, float]:
    """3 s^2 - 2 s^3 with s = phi / end, held at 1 after end, and its derivatives in phi."""
    s = min(max(phi / end, 0.0), 1.0)
    moving = 1.0 if phi < end else 0.0
    return 3.0 * s**2 - 2.0 * s**3, moving * (6.0 * s - 6.0 * s**2) / end, moving * (6.0 - 12.0 * s) / end**2


@kernel
def swing_leg(fc: np.ndarray, phi: float, p1: np.ndarray, p2: np.ndarray, z_apex: float, jump: bool,
              p_planner: np.ndarray, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:
    """f_swing(phi, p1, p2) of one leg (thesis 5.2.3, Figure 5.6): fills pos, vel, acc (3) with f and
    its first two derivatives in the swing phase phi (divide by T_swing, T_swing^2 for time).

    Both behaviours run from p1 to p_target = p2 + p_planner (Eq. 5.34); p_planner is the config's
    landing_offset while stepping (jump False), the jump's tuck (JumpConfig.swing_target: the most
    ground clearance in flight) while jumping (jump True).
    - xy: cubics with zero velocity at both ends that finish at phi = xy_finish < 1 (swing-leg
      retraction): the foot has stopped in xy before it touches down, so an early touch-down does
      not push the wheel along the direction of travel.
    - z, jumping: one such cubic over the whole swing.
    - z, stepping: two quartics meeting at (phi_apex, z_top) with zero velocity at lift-off, apex
      and touch-down, z_top = max(z_start, z_target) + z_apex. Each is z_from + (z_to - z_from) u_c(s)
      with u_c(s) = (3 + c) s^2 - (2 + 2c) s^3 + c s^4: u(0) = 0, u(1) = 1, u'(0) = u'(1) = 0 leave one
      free parameter c (c = 0 is the cubic); u' = s (1 - s) (6 + 2c - 4 c s) >= 0 for c in [-3, 3].
      u''(0) = 2 (3 + c), u''(1) = 2c - 6: with c > 0 the foot leaves the ground fast (lift_shape)
      and arrives at it slowly (land_shape), as the thesis configures them.
    """
    phi = min(max(phi, 0.0), 1.0)
    u, du, ddu = _cubic(phi, fc[Param.xy_finish])
    for k in range(2):
        target = p2[k] + (p_planner[k] if jump else fc[Param.landing_offset_x + k])
        d = target - p1[k]
        pos[k] = p1[k] + d * u
        vel[k] = d * du
        acc[k] = d * ddu
    if jump:
        target_z = p2[2] + p_planner[2]
        u, du, ddu = _cubic(phi, 1.0)
        d_z = target_z - p1[2]
        pos[2] = p1[2] + d_z * u
        vel[2] = d_z * du
        acc[2] = d_z * ddu
        return
    z0, zt = p1[2], p2[2] + fc[Param.landing_offset_z]
    z_top = max(z0, zt) + z_apex
    pa = fc[Param.phi_apex]
    rising = phi < pa
    s = phi / pa if rising else (phi - pa) / (1.0 - pa)
    c = fc[Param.lift_shape] if rising else fc[Param.land_shape]
    u = (3.0 + c) * s**2 - (2.0 + 2.0 * c) * s**3 + c * s**4
    du = 2.0 * (3.0 + c) * s - 3.0 * (2.0 + 2.0 * c) * s**2 + 4.0 * c * s**3
    ddu = 2.0 * (3.0 + c) - 6.0 * (2.0 + 2.0 * c) * s + 12.0 * c * s**2
    h = z_top - z0 if rising else zt - z_top
    span = pa if rising else 1.0 - pa
    pos[2] = (z0 if rising else z_top) + h * u
    vel[2] = h * du / span
    acc[2] = h * ddu / span**2


@kernel
def landing_offsets(fc: np.ndarray, t_stance: np.ndarray, p_dot: np.ndarray, omega: np.ndarray,
                    rsh: np.ndarray, v_step: np.ndarray, v_drive: np.ndarray, height: float) -> np.ndarray:
    """p_off (4, 3) of Eq. 5.23-5.27 for one body state, R frame, relative to the shoulder at touch-down.

    p_sym = t_stance / 2 (v_hat + v_sh) + k1 (v_hat - v_g^cmd) + k2 v_sh (Eq. 5.24), v_hat = p_dot - v_d^cmd
    (Eq. 5.26), v_sh = omega x rsh with rsh = R(theta) p_sh (Eq. 5.27); p_cen = h / (2 g) p_dot x omega
    (Eq. 5.25). Only xy is an offset (z is left 0: the landing height is the ground's, the caller's);
    each axis clamped to +-max_offset, as Cheetah-Software clamps its footstep, so no target leaves the
    leg's reach.
    """
    out = np.zeros((4, 3))
    v_hat = np.empty(3)
    for k in range(3):
        v_hat[k] = p_dot[k] - v_drive[k]
    scale = height / (2.0 * GRAVITY)
    cen = np.array([p_dot[1] * omega[2] - p_dot[2] * omega[1], p_dot[2] * omega[0] - p_dot[0] * omega[2],
                    p_dot[0] * omega[1] - p_dot[1] * omega[0]])
    lim = fc[Param.max_offset]
    for i in range(4):
        v_sh = (omega[1] * rsh[i, 2] - omega[2] * rsh[i, 1], omega[2] * rsh[i, 0] - omega[0] * rsh[i, 2])
        for k in range(2):
            sym = 0.5 * t_stance[i] * (v_hat[k] + v_sh[k]) + fc[Param.k1] * (v_hat[k] - v_step[k]) \
                + fc[Param.k2] * v_sh[k]
            out[i, k] = min(max(sym + scale * cen[k], -lim), lim)
    return out
