"""Pose error metrics on arrays of 3D or 2D keypoints (pure functions).

Inputs are ``(F, K, 3)`` (or ``(F, K, 2)``) arrays of predicted and ground-truth keypoints
with an optional ``(F, K) bool`` validity mask; a keypoint counts only where the mask is
true. 3D results are returned in millimetres (inputs in metres), 2D results in pixels.
"""

from __future__ import annotations

import numpy as np

MM = 1000.0


def _mask(shape: tuple[int, ...], valid: np.ndarray | None) -> np.ndarray:
    if valid is None:
        return np.ones(shape[:2], dtype=bool)
    return np.asarray(valid, dtype=bool)


def root_align(points: np.ndarray, root: tuple[int, ...]) -> np.ndarray:
    """Subtract the per-frame mean of the ``root`` keypoints: ``(F, K, 3)`` -> ``(F, K, 3)``."""
    return points - points[:, list(root)].mean(axis=1, keepdims=True)


def procrustes(source: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity transform (s, R, t) minimising ``||s R source_k + t - target_k||^2``.

    ``source``, ``target``: ``(K, 3)``. Returns scale, ``(3, 3)`` rotation (det +1) and
    ``(3,)`` translation (Umeyama's closed form).
    """
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    xs, xt = source - mu_s, target - mu_t
    var_s = (xs**2).sum()
    if var_s <= 0:
        return 1.0, np.eye(3), mu_t - mu_s
    u, sv, vt = np.linalg.svd(xt.T @ xs)
    d = np.sign(np.linalg.det(u @ vt))
    fix = np.diag([1.0, 1.0, d])
    rot = u @ fix @ vt
    scale = float((sv * np.diag(fix)).sum() / var_s)
    return scale, rot, mu_t - scale * rot @ mu_s


def procrustes_align(
    pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None
) -> np.ndarray:
    """Align each frame of ``pred`` to ``gt`` by its own similarity transform (valid points)."""
    mask = _mask(pred.shape, valid)
    out = np.array(pred, dtype=float, copy=True)
    for f in range(pred.shape[0]):
        m = mask[f]
        if m.sum() < 3:
            continue
        s, r, t = procrustes(pred[f, m], gt[f, m])
        out[f] = s * pred[f] @ r.T + t
    return out


def mean_error(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Mean Euclidean distance over valid keypoints (same unit as the inputs); nan if none."""
    mask = _mask(pred.shape, valid)
    if not mask.any():
        return float("nan")
    return float(np.linalg.norm(pred - gt, axis=-1)[mask].mean())


def mpjpe(
    pred: np.ndarray, gt: np.ndarray, root: tuple[int, ...] | None, valid: np.ndarray | None = None
) -> float:
    """Mean per-joint position error in mm, after root alignment when ``root`` is given."""
    if root is not None:
        pred, gt = root_align(pred, root), root_align(gt, root)
    return MM * mean_error(pred, gt, valid)


def pa_mpjpe(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None) -> float:
    """MPJPE in mm after a per-frame Procrustes (similarity) alignment."""
    return MM * mean_error(procrustes_align(pred, gt, valid), gt, valid)


def acceleration(points: np.ndarray) -> np.ndarray:
    """Second finite difference over frames: ``(F, K, D)`` -> ``(F - 2, K, D)`` per frame^2."""
    return points[:-2] - 2.0 * points[1:-1] + points[2:]


def _accel_mask(valid: np.ndarray) -> np.ndarray:
    return valid[:-2] & valid[1:-1] & valid[2:]


def accel_error(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Mean norm of the acceleration difference, mm/frame^2 (needs 3 consecutive frames)."""
    if pred.shape[0] < 3:
        return float("nan")
    mask = _accel_mask(_mask(pred.shape, valid))
    return MM * mean_error(acceleration(pred), acceleration(gt), mask)


def jitter(points: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Mean norm of the acceleration of ``points`` alone, mm/frame^2 (no ground truth)."""
    if points.shape[0] < 3:
        return float("nan")
    mask = _accel_mask(_mask(points.shape, valid))
    acc = acceleration(points)
    return MM * mean_error(acc, np.zeros_like(acc), mask)


def pck(
    pred: np.ndarray, gt: np.ndarray, threshold: float | np.ndarray, valid: np.ndarray | None = None
) -> float:
    """Fraction of valid keypoints within ``threshold`` (scalar, or ``(F,)`` per frame)."""
    mask = _mask(pred.shape, valid)
    if not mask.any():
        return float("nan")
    dist = np.linalg.norm(pred - gt, axis=-1)
    thr = np.broadcast_to(np.asarray(threshold, dtype=float).reshape(-1, 1), dist.shape)
    return float((dist <= thr)[mask].mean())
