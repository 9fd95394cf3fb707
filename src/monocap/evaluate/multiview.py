"""Multi-view pseudo ground truth: calibrated cameras, weighted DLT triangulation with
outlier rejection, and the search for the views' frame offsets (pure functions;
docs/eval.md, "Multi-view pseudo ground truth").

Axis letters: C cameras, F frames, K keypoints. 2D points are pixels of each camera's
video as detected (lens distortion included); 3D points are metres in the calibration's
world frame. ``x_cam = R @ X_world + t`` with OpenCV camera axes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from monocap.errors import BadGroundTruth

MIN_CONF = 0.3  # detections below this confidence are not used
MAX_ERROR_PX = 20.0  # a view whose reprojection error exceeds this is rejected


@dataclass(frozen=True)
class CalibratedCamera:
    """``K (3, 3)`` intrinsics pixels, ``dist (5,)`` OpenCV k1 k2 p1 p2 k3, ``R (3, 3)`` and
    ``t (3,)`` metres world -> camera, ``size`` (W, H) pixels of the video."""

    name: str
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: tuple[int, int]

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World ``(..., 3)`` -> this camera's coordinates ``(..., 3)``, metres."""
        return points @ self.R.T + self.t

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """This camera's coordinates ``(..., 3)`` -> world ``(..., 3)``, metres."""
        return (points - self.t) @ self.R

    @property
    def intrinsics(self) -> dict[str, float]:
        """fx, fy, cx, cy (for ``monocap detect --intrinsics``)."""
        k = self.K
        return {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2]}


def load_cameras(path: Path) -> dict[str, CalibratedCamera]:
    """Read a ``cameras.json`` (docs/eval.md: ``cameras.<name>`` with ``K``,
    ``distortion_opencv``, ``R_world_to_cam``, ``t_world_to_cam`` and ``video`` width and
    height, or ``image_size``)."""
    try:
        data = json.loads(Path(path).read_text())
        out = {}
        for name, c in data["cameras"].items():
            video = c.get("video", {})
            size = (
                int(video.get("width", c["image_size"][0])),
                int(video.get("height", c["image_size"][1])),
            )
            out[name] = CalibratedCamera(
                name,
                np.asarray(c["K"], np.float64),
                np.asarray(c.get("distortion_opencv", [0.0] * 5), np.float64),
                np.asarray(c["R_world_to_cam"], np.float64),
                np.asarray(c["t_world_to_cam"], np.float64),
                size,
            )
    except (OSError, ValueError, KeyError, TypeError, IndexError) as err:
        raise BadGroundTruth(f"{path}: not a readable cameras.json ({err})") from err
    return out


def crop_hypotheses(cam: CalibratedCamera, calibrated_width: int) -> dict[str, CalibratedCamera]:
    """Readings of a camera whose video is narrower than its calibration: the columns cut
    on the right (``right``), evenly on both sides (``centre``), on the left (``left``), or
    the image scaled (``scaled``). Returns ``{name: camera}`` (one entry when widths agree)."""
    w = cam.size[0]
    if w == calibrated_width:
        return {"as-is": cam}
    cut = calibrated_width - w
    out = {}
    for name, shift in (("right", 0.0), ("centre", cut / 2), ("left", float(cut))):
        k = cam.K.copy()
        k[0, 2] -= shift
        out[name] = replace(cam, K=k)
    k = cam.K.copy()
    k[0, :] *= w / calibrated_width
    out["scaled"] = replace(cam, K=k)
    return out


def project(cam: CalibratedCamera, points: np.ndarray) -> np.ndarray:
    """World points ``(..., 3)`` -> pixels ``(..., 2)`` with the lens distortion; NaN in, NaN
    out (and for points behind the camera)."""
    flat = points.reshape(-1, 3)
    out = np.full((len(flat), 2), np.nan)
    z = cam.to_camera(flat)[:, 2]
    ok = np.isfinite(flat).all(axis=1) & (z > 1e-6)
    if ok.any():
        rvec, _ = cv2.Rodrigues(cam.R)
        uv, _ = cv2.projectPoints(flat[ok], rvec, cam.t, cam.K, cam.dist)
        out[ok] = uv.reshape(-1, 2)
    return out.reshape(points.shape[:-1] + (2,))


def undistort(cam: CalibratedCamera, xy: np.ndarray) -> np.ndarray:
    """Detected pixels ``(..., 2)`` -> the pixels an ideal pinhole with ``K`` would see."""
    flat = xy.reshape(-1, 2).astype(np.float64)
    out = np.full_like(flat, np.nan)
    ok = np.isfinite(flat).all(axis=1)
    if ok.any():
        und = cv2.undistortPoints(flat[ok].reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K)
        out[ok] = und.reshape(-1, 2)
    return out.reshape(xy.shape)


def _dlt(proj: np.ndarray, xy: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Weighted DLT for N points at once: ``proj (C, 3, 4)``, pinhole pixels ``xy (N, C, 2)``,
    ``weight (N, C)`` (0: view unused) -> ``(N, 3)`` world points."""
    x = np.nan_to_num(xy[..., 0])[..., None]
    y = np.nan_to_num(xy[..., 1])[..., None]
    r1 = x * proj[None, :, 2] - proj[None, :, 0]  # (N, C, 4)
    r2 = y * proj[None, :, 2] - proj[None, :, 1]
    a = np.concatenate([r1, r2], axis=1)  # (N, 2C, 4)
    # unit rows times the weight: a view's confidence, not its distance, sets its influence
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    w2 = np.concatenate([weight, weight], axis=1)[..., None]
    a = np.where(norm > 0, a / np.maximum(norm, 1e-12), 0.0) * w2
    _, _, vt = np.linalg.svd(a)
    h = vt[:, -1]
    return h[:, :3] / np.where(np.abs(h[:, 3:]) > 1e-12, h[:, 3:], np.nan)


@dataclass(frozen=True)
class Triangulation:
    """``points (..., 3)`` world metres (NaN: fewer than two consistent views); ``error_px
    (...)`` mean reprojection error over the views used; ``views (..., C) bool`` which
    views were used; ``per_view_px (..., C)`` each view's reprojection error (NaN: unused)."""

    points: np.ndarray
    error_px: np.ndarray
    views: np.ndarray
    per_view_px: np.ndarray


def triangulate(
    cams: list[CalibratedCamera],
    xy: np.ndarray,
    conf: np.ndarray,
    min_conf: float = MIN_CONF,
    max_error_px: float = MAX_ERROR_PX,
) -> Triangulation:
    """Triangulate detections ``xy (C, ..., 2)`` pixels with confidences ``conf (C, ...)``.

    Views with confidence >= ``min_conf`` take part, weighted by their confidence (DLT on
    undistorted points). Then, while the worst view's reprojection error exceeds
    ``max_error_px``, that view is dropped (if more than two remain) and the point is
    triangulated again; a point whose last two views still disagree is rejected.
    """
    n_c = len(cams)
    lead = xy.shape[1:-1]
    pin = np.stack([undistort(c, xy[i]).reshape(-1, 2) for i, c in enumerate(cams)], axis=1)
    raw = np.stack([xy[i].reshape(-1, 2) for i in range(n_c)], axis=1)  # (N, C, 2)
    w = np.stack([conf[i].reshape(-1) for i in range(n_c)], axis=1).astype(np.float64)
    use = (w >= min_conf) & np.isfinite(pin).all(axis=-1)
    proj = np.stack([c.K @ np.hstack([c.R, c.t[:, None]]) for c in cams])
    for _ in range(n_c):
        ok = use.sum(axis=1) >= 2
        pts = np.full((len(w), 3), np.nan)
        if ok.any():
            pts[ok] = _dlt(proj, pin[ok], np.where(use[ok], w[ok], 0.0))
        err = np.stack(
            [np.linalg.norm(project(c, pts) - raw[:, i], axis=-1) for i, c in enumerate(cams)],
            axis=1,
        )
        err = np.where(use, err, np.nan)
        filled = np.where(np.isfinite(err), err, -1.0)
        worst = np.argmax(filled, axis=1)
        bad = ok & (filled.max(axis=1) > max_error_px)
        drop = bad & (use.sum(axis=1) > 2)
        if not drop.any():
            break
        use[np.flatnonzero(drop), worst[drop]] = False
    ok = (use.sum(axis=1) >= 2) & ~bad & np.isfinite(pts).all(axis=1)
    pts[~ok] = np.nan
    use &= ok[:, None]
    err = np.where(use, err, np.nan)
    mean = np.where(
        ok, np.nansum(np.nan_to_num(err), axis=1) / np.maximum(use.sum(axis=1), 1), np.nan
    )
    return Triangulation(
        pts.reshape(lead + (3,)),
        mean.reshape(lead),
        use.reshape(lead + (n_c,)),
        err.reshape(lead + (n_c,)),
    )


def shift_frames(xy: np.ndarray, conf: np.ndarray, offset: int) -> tuple[np.ndarray, np.ndarray]:
    """One view's ``xy (F, K, 2)`` and ``conf (F, K)`` re-indexed so that row f holds its
    frame ``f + offset`` (rows without a frame: NaN and 0)."""
    n = xy.shape[0]
    out_xy = np.full_like(xy, np.nan, dtype=np.float64)
    out_c = np.zeros_like(conf, dtype=np.float64)
    src = np.arange(n) + offset
    ok = (src >= 0) & (src < n)
    out_xy[ok] = xy[src[ok]]
    out_c[ok] = conf[src[ok]]
    return out_xy, out_c


def consistency_px(
    cams: list[CalibratedCamera], xy: np.ndarray, conf: np.ndarray, offsets: list[int]
) -> float:
    """Median reprojection error (px) of triangulating ``xy (C, F, K, 2)`` with view c's
    frame ``f + offsets[c]`` taken as the instant f (no outlier rejection, so a wrong
    offset shows)."""
    shifted = [shift_frames(xy[c], conf[c], offsets[c]) for c in range(len(cams))]
    tri = triangulate(
        cams,
        np.stack([s[0] for s in shifted]),
        np.stack([s[1] for s in shifted]),
        max_error_px=np.inf,
    )
    err = tri.error_px[np.isfinite(tri.error_px)]
    return float(np.median(err)) if err.size else float("inf")


def sync_offsets(
    cams: list[CalibratedCamera],
    xy: np.ndarray,
    conf: np.ndarray,
    max_offset: int = 10,
    rounds: int = 2,
) -> tuple[list[int], float]:
    """Frame offsets ``(C,)`` (view 0 fixed at 0) that make the views' detections
    ``xy (C, F, K, 2)`` most consistent: each view is first paired with view 0 alone, then
    every offset is revisited with all views (coordinate descent over ``-max_offset ..
    max_offset``). Returns the offsets and the final :func:`consistency_px`."""
    n_c = len(cams)
    offsets = [0] * n_c
    span = range(-max_offset, max_offset + 1)
    for c in range(1, n_c):
        pair = [cams[0], cams[c]]
        scores = [consistency_px(pair, xy[[0, c]], conf[[0, c]], [0, o]) for o in span]
        offsets[c] = list(span)[int(np.argmin(scores))]
    for _ in range(rounds):
        changed = False
        for c in range(1, n_c):
            scores = [
                consistency_px(cams, xy, conf, offsets[:c] + [o] + offsets[c + 1 :]) for o in span
            ]
            best = list(span)[int(np.argmin(scores))]
            changed |= best != offsets[c]
            offsets[c] = best
        if not changed:
            break
    return offsets, consistency_px(cams, xy, conf, offsets)
