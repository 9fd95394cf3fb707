"""Attribute interpolation over fragments, bilinear image sampling, UV-to-texel mapping."""

from __future__ import annotations

import cv2
import numpy as np

from monocap.render.raster import Fragments


def interpolate_covered(
    fragments: Fragments, attributes: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`interpolate` but only at covered pixels, for callers that need no image.

    Returns ``(N,) int64`` flat pixel indices into the window and ``(N, C) float64`` values.
    """
    attr = np.asarray(attributes, dtype=np.float64)
    if attr.ndim == 1:
        attr = attr[:, None]
    tri_flat = fragments.tri_id.ravel()
    flat = np.flatnonzero(tri_flat >= 0)
    tri = tri_flat[flat]
    corner = np.take(np.asarray(faces, dtype=np.int64), tri, axis=0)  # (N, 3)
    bary = np.take(fragments.bary.reshape(-1, 3), flat, axis=0).astype(np.float64)
    # np.take of whole rows is several times faster than fancy indexing here.
    out = bary[:, 0:1] * np.take(attr, corner[:, 0], axis=0)
    out += bary[:, 1:2] * np.take(attr, corner[:, 1], axis=0)
    out += bary[:, 2:3] * np.take(attr, corner[:, 2], axis=0)
    return flat, out


def interpolate(fragments: Fragments, attributes: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-pixel attributes from per-vertex ones, weighted by the fragments' barycentrics.

    attributes: ``(N, C)`` float, one row per vertex that ``faces`` indexes (vertices for
    positions, colours and normals; uv vertices with the uv triangles for texture coordinates).
    faces: ``(T, 3)`` int, the triangles the fragments' ``tri_id`` refers to.
    Returns ``(H, W, C) float32``, 0 on background pixels.
    """
    h, w = fragments.tri_id.shape
    flat, values = interpolate_covered(fragments, attributes, faces)
    out = np.zeros((h * w, values.shape[1]), dtype=np.float32)
    out[flat] = values
    return out.reshape(h, w, values.shape[1])


# cv2.remap needs maps narrower than SHRT_MAX: points go in rows of this many.
_REMAP_ROW = 1024


def sample_bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``image`` at continuous pixel coordinates (pixel centres at integers).

    image: ``(H, W)`` or ``(H, W, C)``, any numeric dtype. x, y: ``(N,)`` pixels; points
    outside are clamped to the border (the replicate rule of OpenCV).
    Returns ``(N,)`` or ``(N, C)`` float32. float32 images of up to 4 channels go through
    ``cv2.remap`` (several times faster on scattered points); others through numpy.
    """
    img = np.asarray(image)
    n = len(x)
    if img.dtype == np.float32 and (img.ndim == 2 or img.shape[2] <= 4) and n > 0:
        rows = -(-n // _REMAP_ROW)
        maps = np.zeros((2, rows * _REMAP_ROW), dtype=np.float32)
        maps[0, :n], maps[1, :n] = x, y
        shape = (rows, _REMAP_ROW)
        out = cv2.remap(
            img,
            maps[0].reshape(shape),
            maps[1].reshape(shape),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        return out.reshape((rows * _REMAP_ROW,) + img.shape[2:])[:n]
    h, w = img.shape[:2]
    xs = np.clip(np.asarray(x, dtype=np.float64), 0.0, w - 1.0)
    ys = np.clip(np.asarray(y, dtype=np.float64), 0.0, h - 1.0)
    x0 = np.minimum(xs.astype(np.int64), max(w - 2, 0))
    y0 = np.minimum(ys.astype(np.int64), max(h - 2, 0))
    dx = np.where(w > 1, 1, 0)
    dy = np.where(h > 1, w, 0)
    tx = (xs - x0).astype(np.float32)
    ty = (ys - y0).astype(np.float32)
    if img.ndim == 3:
        tx, ty = tx[:, None], ty[:, None]
    flat = img.reshape((h * w,) + img.shape[2:]).astype(np.float32, copy=False)
    base = y0 * w + x0
    p00, p01 = np.take(flat, base, axis=0), np.take(flat, base + dx, axis=0)
    p10, p11 = np.take(flat, base + dy, axis=0), np.take(flat, base + dy + dx, axis=0)
    top = p00 + (p01 - p00) * tx
    bottom = p10 + (p11 - p10) * tx
    return (top + (bottom - top) * ty).astype(np.float32)


def uv_to_texel(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Texture coordinates to texel coordinates of an ``(Ht, Wt)`` texture image.

    uv: ``(N, 2)`` in [0, 1], u to the right, v up (the OBJ / glTF-flipped / trimesh rule):
    ``(0, 1)`` is the top-left corner of the image, ``(1, 0)`` the bottom-right corner.
    Returns ``(N, 2) float64``, pixel coordinates with texel centres at integers.
    """
    ht, wt = int(size[0]), int(size[1])
    p = np.asarray(uv, dtype=np.float64)
    return np.stack([p[:, 0] * wt - 0.5, (1.0 - p[:, 1]) * ht - 0.5], axis=1)
