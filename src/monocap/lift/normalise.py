"""Pre- and post-processing of the 2D-to-3D lifter (pure numpy; docs/lifter.md).

The lifter sees a window of T frames of the K = 24 keypoints fit's 2D terms use (the 18 body
keypoints, then the left and the right foot's big toe, small toe and heel). Positions are
normalised to the camera's intrinsics and the person's box in three steps:

1. pixels to viewing rays ``((u - cx) / fx, (v - cy) / fy, 1)``;
2. a *virtual camera*: the rotation ``R`` that turns the ray through the centre of the
   centre frame's box onto the optical axis, and the rays re-projected through it, so a
   person off the image centre looks as one in the centre would (the network never learns
   the perspective of image positions);
3. the box: coordinates divided by the larger side ``s`` of the centre frame's box (in the
   virtual image), so the person is about one unit tall whatever the resolution, focal
   length or distance. ``log(s)`` is passed on: it tells how strong the perspective is.

Missing keypoints (confidence below :data:`MIN_CONF`, or NaN) enter as (0, 0, 0): the third
channel is the confidence, so the network sees what is masked. The network answers in the
virtual camera's axes; :func:`to_camera` rotates its directions and keypoints back with
``R^T``. All functions take any leading batch axes ``N...`` (training uses the same code).
"""

from __future__ import annotations

import numpy as np

from monocap import skeleton

# The K keypoints, in the order of the body model's point set ("body", "L_foot", "R_foot").
KEYPOINT_NAMES: tuple[str, ...] = (
    skeleton.BODY_KEYPOINTS
    + tuple(f"L_{n}" for n in skeleton.FOOT_KEYPOINTS)
    + tuple(f"R_{n}" for n in skeleton.FOOT_KEYPOINTS)
)
N_KEYPOINTS = len(KEYPOINT_NAMES)
# The P parts the network gives a direction for: the body parts of fit's POF term.
PARTS: np.ndarray = skeleton.parts_array(skeleton.BODY_PARTS)
N_PARTS = len(PARTS)
# The root of the root-relative keypoints: the midpoint of the hips.
ROOT_KEYPOINTS = (skeleton.BODY_KEYPOINTS.index("R_hip"), skeleton.BODY_KEYPOINTS.index("L_hip"))
# Below this confidence a keypoint counts as missing (fit's box uses the same threshold).
MIN_CONF = 0.2
# Normalised coordinates are clipped to this range (a detection far outside the box is wrong).
CLIP = 3.0
# The lifter's mirror image: keypoint k of a left-right mirrored person is MIRROR[k].
_LR = {"R_": "L_", "L_": "R_"}
MIRROR: np.ndarray = np.asarray(
    [
        KEYPOINT_NAMES.index(_LR[n[:2]] + n[2:]) if n[:2] in _LR else i
        for i, n in enumerate(KEYPOINT_NAMES)
    ],
    dtype=np.int64,
)


def window_offsets(window: int) -> np.ndarray:
    """Frame offsets ``(T,) int64`` of an odd window around its centre, e.g. -4 .. 4."""
    if window < 1 or window % 2 == 0:
        raise ValueError(f"the window must be a positive odd number of frames, not {window}")
    return np.arange(window, dtype=np.int64) - window // 2


def stack_keypoints(
    body_xy: np.ndarray, body_conf: np.ndarray, feet_xy: np.ndarray, feet_conf: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Detect's fields to the lifter's K keypoints.

    body_xy ``(..., 18, 2)`` px, body_conf ``(..., 18)``, feet_xy ``(..., 2, 3, 2)`` px and
    feet_conf ``(..., 2, 3)`` (left, right foot). Returns uv ``(..., 24, 2)`` float64 pixels
    and conf ``(..., 24)`` float64.
    """
    body_xy = np.asarray(body_xy, np.float64)
    feet_xy = np.asarray(feet_xy, np.float64)
    lead = body_xy.shape[:-2]
    uv = np.concatenate([body_xy, feet_xy.reshape(*lead, 6, 2)], axis=-2)
    conf = np.concatenate(
        [np.asarray(body_conf, np.float64), np.asarray(feet_conf, np.float64).reshape(*lead, 6)],
        axis=-1,
    )
    return uv, conf


def look_rotation(ray: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` taking each ray ``(..., 3)`` onto +z (the smallest turn)."""
    ray = np.asarray(ray, np.float64)
    u = ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, z)
    s = np.linalg.norm(axis, axis=-1)
    c = u[..., 2]
    k = axis / np.where(s > 1e-12, s, 1.0)[..., None]
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(kx)
    kmat = np.stack(
        [
            np.stack([zero, -kz, ky], -1),
            np.stack([kz, zero, -kx], -1),
            np.stack([-ky, kx, zero], -1),
        ],
        -2,
    )
    eye = np.broadcast_to(np.eye(3), kmat.shape)
    # Rodrigues with sin = s, cos = c: I + s K + (1 - c) K^2.
    return eye + s[..., None, None] * kmat + (1.0 - c)[..., None, None] * (kmat @ kmat)


def _box(points: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre ``(..., 2)``, larger side ``(...,)`` and count of the valid points' box."""
    big = 1e9
    lo = np.where(valid[..., None], points, big).min(axis=-2)
    hi = np.where(valid[..., None], points, -big).max(axis=-2)
    n = valid.sum(axis=-1)
    centre = np.where((n > 0)[..., None], 0.5 * (lo + hi), 0.0)
    side = np.where(n > 1, (hi - lo).max(axis=-1), 0.0)
    return centre, side, n


def normalise(
    uv: np.ndarray, conf: np.ndarray, intrinsics: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The network's inputs for windows of detections.

    uv ``(..., T, K, 2)`` pixels (NaN where missing), conf ``(..., T, K)`` in [0, 1],
    intrinsics ``(4,)`` or ``(..., 4)`` fx, fy, cx, cy pixels. The box is the centre frame's
    (frame ``T // 2``), or the whole window's when the centre frame has fewer than two usable
    keypoints. Returns ``window (..., T, K, 3) float32`` (x, y, confidence), ``log_scale
    (..., 1) float32``, the rotation ``R (..., 3, 3)`` float64 from camera to virtual camera,
    and ``ok (...,) bool``: whether the window had a box (the others hold zeros).
    """
    uv = np.asarray(uv, np.float64)
    conf = np.clip(np.nan_to_num(np.asarray(conf, np.float64), nan=0.0), 0.0, 1.0)
    intr = np.asarray(intrinsics, np.float64)
    lead = uv.shape[:-3]
    t = uv.shape[-3]
    fx, fy, cx, cy = (intr[..., i][..., None, None] for i in range(4))
    rays = np.stack(
        [(uv[..., 0] - cx) / fx, (uv[..., 1] - cy) / fy, np.ones(uv.shape[:-1])], axis=-1
    )
    valid = (conf >= MIN_CONF) & np.isfinite(rays).all(axis=-1)
    rays = np.where(valid[..., None], rays, 0.0)
    mid = t // 2
    centre, _, n_mid = _box(rays[..., mid, :, :2], valid[..., mid, :])
    flat_rays = rays[..., :2].reshape(*lead, -1, 2)
    flat_valid = valid.reshape(*lead, -1)
    centre_all, _, n_all = _box(flat_rays, flat_valid)
    use_mid = n_mid >= 2
    centre = np.where(use_mid[..., None], centre, centre_all)
    rot = look_rotation(np.concatenate([centre, np.ones((*lead, 1))], axis=-1))
    turned = np.einsum("...ab,...tkb->...tka", rot, rays)
    front = turned[..., 2] > 1e-6
    valid &= front
    pts = turned[..., :2] / np.where(front, turned[..., 2], 1.0)[..., None]
    _, side_mid, _ = _box(pts[..., mid, :, :], valid[..., mid, :])
    _, side_all, _ = _box(pts.reshape(*lead, -1, 2), valid.reshape(*lead, -1))
    side = np.where(use_mid, side_mid, side_all)
    ok = (side > 1e-6) & (n_all >= 2)
    scale = np.where(ok, side, 1.0)
    xy = np.clip(pts / scale[..., None, None, None], -CLIP, CLIP)
    c = np.where(valid & ok[..., None, None], conf, 0.0)
    window = np.concatenate([np.where(c[..., None] > 0, xy, 0.0), c[..., None]], axis=-1)
    log_scale = np.where(ok, np.log(scale), 0.0)[..., None]
    return window.astype(np.float32), log_scale.astype(np.float32), rot, ok


def to_camera(rot: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Vectors ``(..., M, 3)`` in the virtual camera back to the camera: ``R^T v``."""
    return np.einsum("...ba,...mb->...ma", np.asarray(rot, np.float64), vectors)


def unit(vectors: np.ndarray) -> np.ndarray:
    """Vectors ``(..., 3)`` scaled to unit length (zero vectors stay zero)."""
    v = np.asarray(vectors, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), 0.0)


def part_directions(points: np.ndarray) -> np.ndarray:
    """Unit directions parent -> child ``(..., P, 3)`` of :data:`PARTS` from ``(..., K, 3)``."""
    p = np.asarray(points, np.float64)
    return unit(p[..., PARTS[:, 1], :] - p[..., PARTS[:, 0], :])


def root_relative(points: np.ndarray) -> np.ndarray:
    """Keypoints ``(..., K, 3)`` minus the midpoint of the hips."""
    p = np.asarray(points, np.float64)
    root = p[..., list(ROOT_KEYPOINTS), :].mean(axis=-2, keepdims=True)
    return p - root
