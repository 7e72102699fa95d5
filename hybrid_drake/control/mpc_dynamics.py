"""The MPC's time-varying single rigid body (thesis 5.4.2) and its exact zero-order hold (5.4.3).

State (13): x = (theta (roll, pitch, yaw), p, omega (in G), pdot, g_z) with p and pdot in G and the
13th state the gravity acceleration g_z = -9.81 m/s^2 (constant: its derivative is zero), so
gravity enters through A instead of an affine term (Eq. 5.48). Input (12): the reaction forces of
the four legs FR, FL, HR, HL in G.

Everything is batched over the N steps of the horizon: arrays carry the step as first axis.
"""

from __future__ import annotations

import numpy as np

NX = 13  # state size with gravity (Eq. 5.48)
NU = 12  # four 3D reaction forces
GRAVITY = 9.81  # m/s^2
GRAVITY_STATE = -GRAVITY  # the value of the 13th state: A's (vz, g) entry is +1 (Eq. 5.48)
THETA, POS, OMEGA, VEL = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)


def euler_rate_matrix(theta: np.ndarray) -> np.ndarray:
    """R'^{-1} of Eq. 4.3 (R~ of Eq. 5.45): theta_dot = R~(theta) omega, for theta (..., 3) -> (..., 3, 3).

    Depends on pitch and yaw only; singular at |pitch| = pi/2, which the planners never command.
    """
    theta = np.asarray(theta, dtype=float)
    sp, cp = np.sin(theta[..., 1]), np.cos(theta[..., 1])
    sy, cy = np.sin(theta[..., 2]), np.cos(theta[..., 2])
    out = np.zeros(theta.shape[:-1] + (3, 3))
    out[..., 0, 0] = cy / cp
    out[..., 0, 1] = sy / cp
    out[..., 1, 0] = -sy
    out[..., 1, 1] = cy
    out[..., 2, 0] = cy * sp / cp
    out[..., 2, 1] = sy * sp / cp
    out[..., 2, 2] = 1.0
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x with [v]x f = v x f, for v (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def world_inertia(R: np.ndarray, inertia_B: np.ndarray) -> np.ndarray:
    """G_I_k = R(theta_k) B_I_k R(theta_k)^T (Eq. 5.46) for R = rotation_rpy(theta) (N, 3, 3)."""
    return R @ inertia_B @ np.swapaxes(R, -1, -2)


def moment_arms(R: np.ndarray, p_feet: np.ndarray, com_B: np.ndarray) -> np.ndarray:
    """r_k^i = p_k^i - p_k^CoM (Eq. 5.43), G axes: feet p_feet (N, 4, 3) relative to the body origin
    (frame R), CoM offset com_B (N, 3) in B rotated into G by R = rotation_rpy(theta) (N, 3, 3).
    Returns (N, 4, 3)."""
    com_G = np.einsum("nij,nj->ni", R, com_B)
    return p_feet - com_G[:, None, :]


def continuous_dynamics(theta: np.ndarray, r: np.ndarray, inertia_G: np.ndarray,
                        mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A_t(theta) (N, 13, 13) and B_t(r, G_I, m) (N, 13, 12) of Eq. 5.47/5.48.

    The omega rows of B hold G_I^{-1} [r^i]x: Eq. 5.44, I omega_dot = sum r x f, solved for
    omega_dot (Eq. 5.47 prints the inertia without its inverse).
    """
    n = theta.shape[0]
    A = np.zeros((n, NX, NX))
    A[:, THETA, OMEGA] = euler_rate_matrix(theta)
    A[:, POS, VEL] = np.eye(3)
    A[:, 11, 12] = 1.0
    B = np.zeros((n, NX, NU))
    inv_I = np.linalg.inv(inertia_G)
    torque = inv_I[:, None] @ skew(r)  # (N, 4, 3, 3)
    B[:, OMEGA, :] = torque.transpose(0, 2, 1, 3).reshape(n, 3, NU)
    inv_m = 1.0 / np.asarray(mass, dtype=float)
    for leg in range(4):
        cols = slice(3 * leg, 3 * leg + 3)
        B[:, 9, cols.start] = B[:, 10, cols.start + 1] = B[:, 11, cols.start + 2] = inv_m
    return A, B


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold: [[A^, B^], [0, I]] = exp(dt M), M = [[A, B], [0, 0]] (Eq. 5.50-5.52).

    For this model M is nilpotent with M^3 = 0: u drives omega and pdot, omega drives theta, pdot
    drives p, g drives pdot, and nothing drives u, omega or g; the longest chain has two links
    (u -> omega -> theta, g -> vz -> z). The exponential series therefore ends after the square,
    exactly: exp(dt M) = I + dt M + dt^2/2 M^2, i.e. A^ = I + dt A + dt^2/2 A^2 and
    B^ = dt B + dt^2/2 A B. Batched over the steps: A (N, 13, 13), B (N, 13, m).
    """
    half = 0.5 * dt * dt
    Ad = np.eye(A.shape[-1]) + dt * A + half * (A @ A)
    Bd = dt * B + half * (A @ B)
    return Ad, Bd


def nilpotency_residual(A: np.ndarray, B: np.ndarray) -> float:
    """max |M^3|, the error bound of `discretize` (0 for the model of Eq. 5.48): A^3 and A^2 B."""
    A2 = A @ A
    return float(max(np.abs(A2 @ A).max(), np.abs(A2 @ B).max()))
