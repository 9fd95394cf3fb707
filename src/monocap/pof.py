"""Joint confidence maps S and 3D Part Orientation Fields L: rasterise and extract (pure).

The paper's representation (§4 and its appendix): for K keypoints and P parts (parent, child),

* ``S`` is ``(K, H, W)``: channel k holds a Gaussian peak of height ``confidence[k]`` and
  standard deviation ``sigma`` map pixels centred on keypoint k.
* ``L`` is ``(3P, H, W)``: channels ``3p:3p+3`` hold the unit 3D vector of part p (from parent
  to child joint, camera coordinates x right, y down, z forward) on the pixels of the part's
  rectangle and zero elsewhere. The rectangle is the one OpenPose uses for Part Affinity
  Fields: the pixels x with ``0 <= v.(x - a) <= |b - a|`` and ``|v_perp.(x - a)| <= width``,
  where a, b are the 2D joints and v the 2D unit vector from a to b. ``width`` (the half
  width, in map pixels; default :data:`LIMB_WIDTH`) is OpenPose's PAF threshold of one map
  pixel at stride 8. A part whose 2D projection is shorter than ``width`` (pointing at or
  away from the camera) has no 2D direction, so its region is the disc of radius ``width``
  around the midpoint of its joints.

Map pixel (u, v) has its centre at coordinates (u, v): the same convention as OpenCV image
pixels, so a keypoint at (3.0, 4.0) sits on the centre of column 3, row 4.

Extraction follows the paper: each keypoint is the maximum of its S channel refined to
sub-pixel precision by a parabola through the logarithm of the 3 x 3 neighbourhood (exact
for a Gaussian peak); each part's orientation is the normalised mean of L sampled along the
segment between its two extracted joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SIGMA = 1.0  # Gaussian std of S peaks, map pixels (OpenPose: 7 px of a 368 crop ~ 0.9 px)
LIMB_WIDTH = 1.0  # half width of a part's rectangle in L, map pixels (OpenPose's PAF width)
SAMPLES = 10  # points sampled along a segment when extracting an orientation


@dataclass(frozen=True)
class Keypoints:
    """Keypoints extracted from S: ``xy (K, 2) float32`` map pixels, ``confidence (K,)``."""

    xy: np.ndarray
    confidence: np.ndarray


@dataclass(frozen=True)
class Orientations:
    """Part orientations: ``dirs (P, 3)`` unit vectors parent -> child in camera axes,
    ``conf (P,)`` in [0, 1]; the one class for detect (float32, from L) and fit (float64).

    From :func:`extract_pofs`, ``conf`` is the length of the mean L vector along the segment
    (1 when every sample holds the same unit vector, 0 when the field is empty there); a
    direction is zero where its confidence is 0.
    """

    dirs: np.ndarray
    conf: np.ndarray


def rasterise_heatmaps(
    xy: np.ndarray,
    confidence: np.ndarray,
    shape: tuple[int, int],
    sigma: float = SIGMA,
) -> np.ndarray:
    """Gaussian-peaked confidence maps.

    xy: ``(K, 2)`` map pixels; confidence: ``(K,)`` peak heights (0 gives an empty channel,
    as do non-finite coordinates). Returns ``(K, H, W) float32``.
    """
    xy = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    conf = np.asarray(confidence, dtype=np.float32).reshape(-1)
    ok = np.isfinite(xy).all(axis=1) & (conf > 0)
    h, w = shape
    # Separable Gaussian: an outer product per keypoint instead of a full (K, H, W) distance.
    safe = np.where(ok[:, None], xy, 0.0)
    gx = np.exp(-((np.arange(w, dtype=np.float32)[None, :] - safe[:, :1]) ** 2) / (2 * sigma**2))
    gy = np.exp(-((np.arange(h, dtype=np.float32)[None, :] - safe[:, 1:]) ** 2) / (2 * sigma**2))
    maps = gy[:, :, None] * gx[:, None, :] * np.where(ok, conf, 0.0)[:, None, None]
    return maps.astype(np.float32)


def part_regions(
    xy: np.ndarray,
    parts: np.ndarray,
    shape: tuple[int, int],
    width: float = LIMB_WIDTH,
) -> np.ndarray:
    """Boolean masks of each part's rectangle (see the module docstring).

    xy: ``(K, 2)`` map pixels; parts: ``(P, 2)`` int (parent, child). Returns ``(P, H, W) bool``;
    a part with a non-finite joint has an empty mask.
    """
    xy = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    parts = np.asarray(parts, dtype=np.int64).reshape(-1, 2)
    h, w = shape
    masks = np.zeros((len(parts), h, w), dtype=bool)
    for p, (m, n) in enumerate(parts):
        a, b = xy[m], xy[n]
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        # Only the part's bounding box (grown by the width) can hold its pixels.
        lo = np.floor(np.minimum(a, b) - width).astype(int)
        hi = np.ceil(np.maximum(a, b) + width).astype(int) + 1
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], w), min(hi[1], h)
        if x0 >= x1 or y0 >= y1:
            continue
        # Rows and columns broadcast: the same values as a full float32 grid, less work.
        xs = np.arange(x0, x1, dtype=np.float32)[None, :]
        ys = np.arange(y0, y1, dtype=np.float32)[:, None]
        d = b - a
        length = float(np.hypot(d[0], d[1]))
        if length < width:
            mid = 0.5 * (a + b)
            masks[p, y0:y1, x0:x1] = (xs - mid[0]) ** 2 + (ys - mid[1]) ** 2 <= width**2
            continue
        v = d / length
        dx, dy = xs - a[0], ys - a[1]
        along = v[0] * dx + v[1] * dy
        across = np.abs(-v[1] * dx + v[0] * dy)
        masks[p, y0:y1, x0:x1] = (along >= 0) & (along <= length) & (across <= width)
    return masks


def rasterise_pofs(
    xy: np.ndarray,
    direction: np.ndarray,
    parts: np.ndarray,
    shape: tuple[int, int],
    valid: np.ndarray | None = None,
    width: float = LIMB_WIDTH,
) -> np.ndarray:
    """Part Orientation Fields.

    xy: ``(K, 2)`` map pixels of the joints; direction: ``(P, 3)`` 3D part vectors (normalised
    here; zero vectors give empty channels); parts: ``(P, 2)``; valid: ``(P,)`` bool or None.
    Returns ``(3P, H, W) float32``, channels x, y, z per part.
    """
    direction = np.asarray(direction, dtype=np.float64).reshape(-1, 3)
    norm = np.linalg.norm(direction, axis=1, keepdims=True)
    unit = np.where(norm > 1e-12, direction / np.maximum(norm, 1e-12), 0.0).astype(np.float32)
    ok = norm[:, 0] > 1e-12
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool).reshape(-1)
    masks = part_regions(xy, parts, shape, width) & ok[:, None, None]
    fields = masks[:, None, :, :] * unit[:, :, None, None]  # (P, 3, H, W)
    return fields.reshape(-1, *shape).astype(np.float32)


def extract_keypoints(maps: np.ndarray) -> Keypoints:
    """Sub-pixel maximum of each channel of S.

    maps: ``(K, H, W)``. Returns keypoints in map pixels and the peak value as confidence;
    a channel whose maximum is not positive gives NaN coordinates and confidence 0.
    """
    maps = np.asarray(maps, dtype=np.float32)
    k, h, w = maps.shape
    flat = maps.reshape(k, -1)
    idx = flat.argmax(axis=1)
    peak = flat[np.arange(k), idx]
    iy, ix = np.divmod(idx, w)
    xy = np.stack([ix, iy], axis=1).astype(np.float32)
    tiny = 1e-6
    value = peak.astype(np.float64)
    for j in range(k):
        if peak[j] <= 0:
            continue
        for axis, (pos, size) in enumerate(((ix[j], w), (iy[j], h))):
            if pos <= 0 or pos >= size - 1:
                continue
            if axis == 0:
                lo, mid, hi = maps[j, iy[j], pos - 1 : pos + 2]
            else:
                lo, mid, hi = maps[j, pos - 1 : pos + 2, ix[j]]
            # A Gaussian is a parabola in log space, so this vertex is exact for S peaks.
            llo, lmid, lhi = np.log(max(lo, tiny)), np.log(max(mid, tiny)), np.log(max(hi, tiny))
            curv = llo - 2 * lmid + lhi
            if curv < 0:
                xy[j, axis] += float(np.clip(0.5 * (llo - lhi) / curv, -0.5, 0.5))
                # The parabola's vertex value: the peak height between the pixels.
                value[j] *= float(np.exp(min(-((llo - lhi) ** 2) / (8 * curv), 1.0)))
    bad = peak <= 0
    xy[bad] = np.nan
    return Keypoints(xy=xy, confidence=np.where(bad, 0.0, value).astype(np.float32))


def _bilinear(channel: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Sample ``(C, H, W)`` at ``(N, 2)`` map pixels, zero outside; returns ``(N, C)``."""
    c, h, w = channel.shape
    x, y = pts[:, 0], pts[:, 1]
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    out = np.zeros((len(pts), c), dtype=np.float64)
    for dx, dy, wgt in (
        (0, 0, (1 - fx) * (1 - fy)),
        (1, 0, fx * (1 - fy)),
        (0, 1, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        vals = np.zeros((len(pts), c))
        vals[inside] = channel[:, yi[inside], xi[inside]].T
        out += vals * wgt[:, None]
    return out


def extract_pofs(
    fields: np.ndarray,
    xy: np.ndarray,
    parts: np.ndarray,
    samples: int = SAMPLES,
) -> Orientations:
    """Orientation of each part: the normalised mean of L along the segment of its joints.

    fields: ``(3P, H, W)``; xy: ``(K, 2)`` map pixels (NaN for missing joints); parts:
    ``(P, 2)``. Samples are bilinear at ``samples`` points strictly inside the segment.
    """
    fields = np.asarray(fields, dtype=np.float32)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    parts = np.asarray(parts, dtype=np.int64).reshape(-1, 2)
    p_count = len(parts)
    h, w = fields.shape[1:]
    fields = fields.reshape(p_count, 3, h, w)
    direction = np.zeros((p_count, 3), dtype=np.float32)
    confidence = np.zeros(p_count, dtype=np.float32)
    # Interior samples: the segment ends sit on the rectangle's edges, where rounding bites.
    t = (np.arange(samples) + 0.5) / samples
    for p, (m, n) in enumerate(parts):
        a, b = xy[m], xy[n]
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        pts = a[None, :] + t[:, None] * (b - a)[None, :]
        mean = _bilinear(fields[p], pts).mean(axis=0)
        norm = float(np.linalg.norm(mean))
        if norm > 1e-6:
            direction[p] = mean / norm
            confidence[p] = min(norm, 1.0)
    return Orientations(dirs=direction, conf=confidence)
