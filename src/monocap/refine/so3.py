"""Rotation math for the sequence smoother: the manifold second difference and its Jacobians.

The acceleration of a joint's rotation at frame m is measured in the tangent space at R_m:
``a_m = log(R_m^T R_{m-1}) + log(R_m^T R_{m+1})``, zero for a rotation at constant angular
velocity, whatever the angles (a person turning round passes pi without a jump, which a
second difference of axis-angle vectors would not survive). Rotations are axis-angle
vectors ``(..., 3)`` radians, as the body model takes them.
"""

from __future__ import annotations

import numpy as np


def hat(w: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` cross-product matrices of ``w (..., 3)``."""
    z = np.zeros(w.shape[:-1])
    return np.stack(
        [
            np.stack([z, -w[..., 2], w[..., 1]], -1),
            np.stack([w[..., 2], z, -w[..., 0]], -1),
            np.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        -2,
    )


def exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of axis-angle vectors ``w (..., 3)`` (Rodrigues)."""
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    k = hat(w)
    small = t < 1e-8
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t**2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t**2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    return np.eye(3) + a * k + b * (k @ k)


def log(r: np.ndarray) -> np.ndarray:
    """Axis-angle vectors ``(..., 3)`` of rotation matrices ``r (..., 3, 3)``, angle in [0, pi]."""
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    t = np.arccos(cos)
    v = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1
    )
    sin = np.sin(t)
    near_pi = t > np.pi - 1e-4
    scale = np.where(t < 1e-8, 0.5 + t**2 / 12.0, t / (2.0 * np.where(sin == 0, 1.0, sin)))
    out = scale[..., None] * v
    if np.any(near_pi):
        # Near pi the antisymmetric part vanishes: take the axis from the symmetric part.
        rp = r[near_pi]
        sym = (rp + np.swapaxes(rp, -1, -2)) / 2.0 - np.eye(3) * cos[near_pi][:, None, None]
        col = np.argmax(np.linalg.norm(sym, axis=-2), axis=-1)
        axis = sym[np.arange(len(rp)), :, col]
        axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
        sign = np.sign(np.einsum("ni,ni->n", axis, v[near_pi]))
        axis *= np.where(sign == 0, 1.0, sign)[:, None]
        out[near_pi] = axis * t[near_pi][:, None]
    return out


def right_jacobian(w: np.ndarray) -> np.ndarray:
    """``J_r(w) (..., 3, 3)``: exp(w + d) = exp(w) exp(J_r(w) d) to first order."""
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    k = hat(w)
    small = t < 1e-6
    ts = np.where(small, 1.0, t)
    a = np.where(small, 0.5 - t**2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - t**2 / 120.0, (ts - np.sin(ts)) / ts**3)
    return np.eye(3) - a * k + b * (k @ k)


def right_jacobian_inv(w: np.ndarray) -> np.ndarray:
    """``J_r(w)^-1 (..., 3, 3)``: log(exp(w) exp(e)) = w + J_r^-1(w) e to first order."""
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    k = hat(w)
    small = t < 1e-6
    ts = np.where(small, 1.0, np.minimum(t, np.pi - 1e-6))
    c = np.where(small, 1.0 / 12.0, 1.0 / ts**2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)))
    return np.eye(3) + 0.5 * k + c * (k @ k)


def accel(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Manifold second difference of ``theta (F, J, 3)`` and its Jacobians (module docstring).

    Returns ``a (F-2, J, 3)`` radians per frame squared at frames 1..F-2, and
    ``d a / d theta`` at the previous, middle and next frame, each ``(F-2, J, 3, 3)``.
    """
    r = exp(theta)
    jr = right_jacobian(theta)
    rm, jm = r[1:-1], jr[1:-1]
    mt = np.swapaxes(rm, -1, -2)
    a_prev = log(mt @ r[:-2])
    a_next = log(mt @ r[2:])
    # d log(R_m^T R_x) / d theta_x = J_r^-1(a) J_r(theta_x);
    # d log(R_m^T R_x) / d theta_m = -J_l^-1(a) J_r(theta_m), with J_l^-1(a) = J_r^-1(-a).
    d_prev = right_jacobian_inv(a_prev) @ jr[:-2]
    d_next = right_jacobian_inv(a_next) @ jr[2:]
    d_mid = -(right_jacobian_inv(-a_prev) + right_jacobian_inv(-a_next)) @ jm
    return a_prev + a_next, d_prev, d_mid, d_next
