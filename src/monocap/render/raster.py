"""Vectorised z-buffer rasteriser: pinhole projection, coverage, depth, barycentrics.

Conventions (the same as OpenCV, so flow, ``cv2.remap`` and ``cv2.projectPoints`` agree):
pixel ``(row i, col j)`` has its centre at the continuous image point ``(x=j, y=i)``; a
pixel is covered by a triangle when its centre lies inside it. Vertex positions are snapped
to a fixed-point grid of ``1 / 2**SUBPIXEL_BITS`` pixel and all coverage tests are exact
integer arithmetic, so a shared edge gives exactly opposite edge functions in its two
triangles and the top-left rule hands every tie pixel to exactly one of them: a mesh is
watertight (no holes, no double cover). Triangles with a vertex at ``z <= near`` are culled,
not clipped: the body stays metres in front of the camera, and clipping would triple the
code for a case that does not occur.

The algorithm: per triangle and pixel row, the covered pixels form one span whose ends come
from the three edge inequalities in closed form (integer floor division); spans are
expanded to fragments, fragments are resolved per pixel with one ``np.maximum.at`` on a key
that packs float32 inverse depth above the triangle id (nearest wins, ties go to the
larger id), and barycentrics are computed only for the winning fragment of each pixel.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS
# Vertices projecting farther than this from the window drop their triangles: with 8
# sub-pixel bits every int64 edge-function product stays below 2**61 (no overflow). Only
# vertices grazing the near plane project that far.
GUARD_PX = float(1 << 21)
_LOW32 = np.uint64(0xFFFFFFFF)


@dataclass(frozen=True)
class Window:
    """A crop box of the source image: top-left pixel ``(x0, y0)`` and size in pixels."""

    x0: int
    y0: int
    width: int
    height: int

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of arrays rasterised into this window."""
        return (self.height, self.width)

    @property
    def slices(self) -> tuple[slice, slice]:
        """``frame[window.slices]``: the window's pixels of a frame it lies inside."""
        return (slice(self.y0, self.y0 + self.height), slice(self.x0, self.x0 + self.width))


@dataclass(frozen=True)
class Fragments:
    """What the rasteriser saw at each pixel of its window.

    tri_id: ``(H, W) int32``, index into the triangles, -1 where no triangle covers the pixel.
    bary: ``(H, W, 3) float32``, barycentric weights of the triangle's three vertices at the
    pixel centre, perspective-correct (weights of the 3D surface point), 0 on background.
    depth: ``(H, W) float32``, metres along z (camera) or 1.0 (flat 2D rasters), inf on
    background.
    window: where the ``(H, W)`` arrays sit in the source image.
    """

    tri_id: np.ndarray
    bary: np.ndarray
    depth: np.ndarray
    window: Window

    @property
    def mask(self) -> np.ndarray:
        """``(H, W) bool``, pixels covered by some triangle."""
        return self.tri_id >= 0


def as_window(window: Window | tuple[int, int, int, int]) -> Window:
    """A :class:`Window` from a Window or an ``(x0, y0, width, height)`` tuple."""
    if isinstance(window, Window):
        return window
    x0, y0, w, h = (int(v) for v in window)
    if w <= 0 or h <= 0:
        raise ValueError(f"window needs a positive size, got {w}x{h}")
    return Window(x0, y0, w, h)


def intrinsics_tuple(camera: Any) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` from a 4-sequence or an object with those attributes."""
    if all(hasattr(camera, name) for name in ("fx", "fy", "cx", "cy")):
        return (float(camera.fx), float(camera.fy), float(camera.cx), float(camera.cy))
    fx, fy, cx, cy = (float(v) for v in camera)
    return (fx, fy, cx, cy)


def project_points(points: np.ndarray, camera: Any) -> np.ndarray:
    """Pinhole projection of ``(N, 3)`` camera-coordinate points (metres).

    Returns ``(N, 2) float64`` pixels of the source image. Points at ``z <= 0`` give inf or
    meaningless values; callers test depth first.
    """
    fx, fy, cx, cy = intrinsics_tuple(camera)
    p = np.asarray(points, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = 1.0 / p[:, 2]
    return np.stack([fx * p[:, 0] * inv_z + cx, fy * p[:, 1] * inv_z + cy], axis=1)


def crop_window(points: np.ndarray, image_size: tuple[int, int], margin: int = 4) -> Window:
    """Bounding box of ``(N, 2)`` pixel points plus ``margin``, clipped to ``(W, H)``.

    The crop to rasterise a person into: only its pixels cost time. An empty or fully
    outside set of points gives a 1x1 window at the clipped position.
    """
    w_img, h_img = int(image_size[0]), int(image_size[1])
    p = np.asarray(points, dtype=np.float64)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return Window(0, 0, 1, 1)
    x0 = int(np.clip(np.floor(p[:, 0].min()) - margin, 0, w_img - 1))
    y0 = int(np.clip(np.floor(p[:, 1].min()) - margin, 0, h_img - 1))
    x1 = int(np.clip(np.ceil(p[:, 0].max()) + margin, x0, w_img - 1))
    y1 = int(np.clip(np.ceil(p[:, 1].max()) + margin, y0, h_img - 1))
    return Window(x0, y0, x1 - x0 + 1, y1 - y0 + 1)


def snap_fixed(xy: np.ndarray) -> np.ndarray:  # used by the naive reference
    """Window pixel coordinates ``(..., 2)`` to the int64 fixed-point grid the tests use."""
    return np.rint(np.asarray(xy, dtype=np.float64) * SUBPIXEL).astype(np.int64)


@dataclass(frozen=True)
class _Setup:
    """Per-triangle edge functions ``E_i(p) = a_i X + b_i Y + c_i`` (fixed point, one 1-D array
    per edge because gathers and reductions over short rows are slow in numpy), oriented so
    the inside is ``E >= 0``; edge i is opposite vertex i and ``E_i(v_i) = area2``."""

    tri: np.ndarray  # (T',) int64, ids of the surviving triangles
    a: tuple[np.ndarray, np.ndarray, np.ndarray]  # (T',) int64 each
    b: tuple[np.ndarray, np.ndarray, np.ndarray]
    c: tuple[np.ndarray, np.ndarray, np.ndarray]
    area2: np.ndarray  # (T',) int64, > 0
    inv_z: tuple[np.ndarray, np.ndarray, np.ndarray]  # (T',) float64, 1/z of the vertices
    rows: tuple[np.ndarray, np.ndarray]  # (T',) int64, first and last pixel row to scan


def _setup(
    px: np.ndarray,
    py: np.ndarray,
    inv_z: np.ndarray,
    faces: np.ndarray,
    keep: np.ndarray,
    shape: tuple[int, int],
    cull: bool,
) -> _Setup:
    """Edge functions of the kept triangles that can touch an ``(H, W)`` window.

    px, py: ``(V,)`` window pixel coordinates of the vertices; faces ``(T, 3)``.
    """
    h, w = shape
    ok_v = (np.abs(px) < GUARD_PX) & (np.abs(py) < GUARD_PX)
    fx = np.where(ok_v, np.rint(px * SUBPIXEL), 0).astype(np.int64)
    fy = np.where(ok_v, np.rint(py * SUBPIXEL), 0).astype(np.int64)
    keep = keep & ok_v[faces].all(axis=1)
    # Bounding boxes first: most of a mesh may lie outside a crop window.
    xs = [fx[faces[:, i]] for i in range(3)]
    ys = [fy[faces[:, i]] for i in range(3)]
    xmin = -(-np.minimum(np.minimum(xs[0], xs[1]), xs[2]) // SUBPIXEL)  # first centre >= min
    xmax = np.maximum(np.maximum(xs[0], xs[1]), xs[2]) // SUBPIXEL
    ymin = -(-np.minimum(np.minimum(ys[0], ys[1]), ys[2]) // SUBPIXEL)
    ymax = np.maximum(np.maximum(ys[0], ys[1]), ys[2]) // SUBPIXEL
    keep &= (xmax >= 0) & (xmin <= w - 1) & (xmin <= xmax)
    keep &= (ymax >= 0) & (ymin <= h - 1) & (ymin <= ymax)
    tri = np.flatnonzero(keep)
    xs = [x[tri] for x in xs]
    ys = [y[tri] for y in ys]
    # Edge i runs from vertex i+1 to i+2: E_i(p) = dx (Y - y1) - dy (X - x1).
    a = [ys[(i + 1) % 3] - ys[(i + 2) % 3] for i in range(3)]
    b = [xs[(i + 2) % 3] - xs[(i + 1) % 3] for i in range(3)]
    c = [-(a[i] * xs[(i + 1) % 3] + b[i] * ys[(i + 1) % 3]) for i in range(3)]
    area2 = a[0] * xs[0] + b[0] * ys[0] + c[0]
    # Negative area2 is a front face in OpenCV camera coordinates (y down, z forward).
    ok = area2 < 0 if cull else area2 != 0
    sel = np.flatnonzero(ok)
    sign = np.where(area2[sel] > 0, 1, -1)
    a = tuple(v[sel] * sign for v in a)
    b = tuple(v[sel] * sign for v in b)
    c = tuple(v[sel] * sign for v in c)
    r0, r1 = np.maximum(ymin[tri[sel]], 0), np.minimum(ymax[tri[sel]], h - 1)
    # A bottom horizontal edge (inside above it) does not own the pixel row it runs through.
    for i in range(3):
        bottom = (a[i] == 0) & (b[i] < 0)
        if bottom.any():
            limit = (c[i] - 1) // np.where(bottom, -b[i] * SUBPIXEL, 1)
            r1 = np.where(bottom, np.minimum(r1, limit), r1)
    tri = tri[sel]
    iz = tuple(inv_z[faces[tri, i]] for i in range(3))
    return _Setup(tri, a, b, c, np.abs(area2[sel]), iz, (r0, r1))


def _spans(s: _Setup, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Covered pixel spans ``(k, row, lo, hi)``: triangle slot, row and inclusive columns."""
    r0, r1 = s.rows
    n_rows = np.maximum(r1 - r0 + 1, 0)
    # Per-triangle values reach their rows by np.repeat (rows come grouped by triangle),
    # which is several times cheaper than a fancy-index gather.
    k = np.repeat(np.arange(len(s.tri)), n_rows)
    first = np.cumsum(n_rows) - n_rows
    row = np.arange(len(k)) - np.repeat(first - r0, n_rows)
    lo = np.zeros(len(k), dtype=np.int64)
    hi = np.full(len(k), width - 1, dtype=np.int64)
    for i in range(3):
        a, b = s.a[i], s.b[i]
        # Top-left rule: a tie (E == 0) belongs to the triangle whose inside lies to the
        # right of the edge (a > 0), or below it when it is horizontal (a == 0, b > 0);
        # otherwise the pixel needs E >= 1. Horizontal edges were folded into the rows.
        bias = np.where((a > 0) | ((a == 0) & (b > 0)), 0, 1)
        # E at column j of a row is a * SUBPIXEL * j + k0 >= 0, so j >= -floor(k0 / step)
        # for a > 0 and j <= floor(k0 / |step|) for a < 0; other edges leave the span be.
        k0 = np.repeat(b * SUBPIXEL, n_rows) * row + np.repeat(s.c[i] - bias, n_rows)
        q = k0 // np.repeat(np.maximum(np.abs(a) * SUBPIXEL, 1), n_rows)
        sgn = np.repeat(np.sign(a).astype(np.int8), n_rows)
        lo = np.maximum(lo, np.where(sgn > 0, -q, 0))
        hi = np.minimum(hi, np.where(sgn < 0, q, width - 1))
    good = np.flatnonzero(hi >= lo)
    return k[good], row[good], lo[good], hi[good]


def _fragments_of_spans(
    s: _Setup, k: np.ndarray, row: np.ndarray, lo: np.ndarray, hi: np.ndarray, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expand spans to fragments: pixel index, triangle slot and inverse depth per fragment."""
    length = hi - lo + 1
    total = int(length.sum())
    start = np.cumsum(length) - length
    ar = np.arange(total)
    pix = np.repeat(row * width + lo - start, length) + ar
    slot = np.repeat(k, length)
    # Inverse depth is affine in the image plane: 1/z(p) = sum_i E_i(p) / area2 / z_i.
    inv_area = 1.0 / s.area2
    ga = sum(s.a[i] * s.inv_z[i] for i in range(3)) * (inv_area * SUBPIXEL)  # per column
    gb = sum(s.b[i] * s.inv_z[i] for i in range(3)) * (inv_area * SUBPIXEL)  # per row
    gc = sum(s.c[i] * s.inv_z[i] for i in range(3)) * inv_area
    gak = ga[k]
    at_start = gak * (lo - start) + gb[k] * row + gc[k]
    inv_depth = np.repeat(at_start, length) + np.repeat(gak, length) * ar
    return pix, slot, inv_depth


def _resolve(
    s: _Setup,
    pix: np.ndarray,
    slot: np.ndarray,
    inv_depth: np.ndarray,
    window: Window,
    perspective: bool,
) -> Fragments:
    """Nearest fragment per pixel, then its barycentrics and depth."""
    h, w = window.shape
    key = inv_depth.astype(np.float32).view(np.uint32).astype(np.uint64) << np.uint64(32)
    key |= slot.astype(np.uint64)
    zbuf = np.zeros(h * w, dtype=np.uint64)
    np.maximum.at(zbuf, pix, key)
    covered = np.flatnonzero(zbuf)
    win = (zbuf[covered] & _LOW32).astype(np.int64)
    py, px = np.divmod(covered, w)
    x, y = (px * SUBPIXEL).astype(np.float64), (py * SUBPIXEL).astype(np.float64)
    # Per-triangle plane coefficients of the weights E_i / area2 (times 1/z_i when
    # perspective-correct), gathered as rows: one np.take of (N, 9) beats nine gathers.
    scale = [1.0 / s.area2 * (s.inv_z[i] if perspective else 1.0) for i in range(3)]
    coef = np.stack(
        [s.a[i] * scale[i] for i in range(3)]
        + [s.b[i] * scale[i] for i in range(3)]
        + [s.c[i] * scale[i] for i in range(3)],
        axis=1,
    )
    m = np.take(coef, win, axis=0)
    lw = [m[:, i] * x + m[:, 3 + i] * y + m[:, 6 + i] for i in range(3)]
    total = lw[0] + lw[1] + lw[2]
    tri_id = np.full(h * w, -1, dtype=np.int32)
    tri_id[covered] = s.tri[win]
    bary = np.zeros((h * w, 3), dtype=np.float32)
    norm = 1.0 / total
    for i in range(3):
        bary[covered, i] = lw[i] * norm
    depth = np.full(h * w, np.inf, dtype=np.float32)
    depth[covered] = norm if perspective else 1.0
    return Fragments(tri_id.reshape(h, w), bary.reshape(h, w, 3), depth.reshape(h, w), window)


def _raster(
    px: np.ndarray,
    py: np.ndarray,
    inv_z: np.ndarray,
    faces: np.ndarray,
    keep: np.ndarray,
    window: Window,
    cull: bool,
    perspective: bool,
) -> Fragments:
    s = _setup(px, py, inv_z, faces, keep, window.shape, cull)
    k, row, lo, hi = _spans(s, window.width)
    pix, slot, inv_depth = _fragments_of_spans(s, k, row, lo, hi, window.width)
    log.debug("raster: %d triangles, %d spans, %d fragments", len(s.tri), len(k), len(pix))
    return _resolve(s, pix, slot, inv_depth, window, perspective)


def _camera_setup(
    vertices: np.ndarray, triangles: np.ndarray, camera: Any, win: Window, near: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(triangles, dtype=np.int64)
    z = v[:, 2]
    front = z > near
    xy = project_points(np.where(front[:, None], v, 1.0), camera)
    keep = front[f].all(axis=1)
    inv_z = np.where(front, 1.0 / np.where(front, z, 1.0), 0.0)
    return xy[:, 0] - win.x0, xy[:, 1] - win.y0, inv_z, f, keep


def rasterize(
    vertices: np.ndarray,
    triangles: np.ndarray,
    camera: Any,
    window: Window | tuple[int, int, int, int],
    *,
    near: float = 1e-3,
    cull_backfaces: bool = False,
) -> Fragments:
    """Z-buffer rasterisation of a mesh seen by a pinhole camera, into a crop window.

    vertices: ``(V, 3)`` float, metres, camera coordinates (OpenCV).
    triangles: ``(T, 3)`` int, vertex indices.
    camera: ``(fx, fy, cx, cy)`` pixels, or an object with those attributes.
    window: crop box ``(x0, y0, width, height)`` of the source image; only its pixels cost.
    near: triangles with any vertex at ``z <= near`` metres are dropped.
    cull_backfaces: drop triangles facing away from the camera (outward normals from
    counter-clockwise winding, as trimesh and OBJ files use).
    """
    win = as_window(window)
    px, py, inv_z, f, keep = _camera_setup(vertices, triangles, camera, win, near)
    return _raster(px, py, inv_z, f, keep, win, cull_backfaces, perspective=True)


def rasterize_2d(
    points: np.ndarray,
    triangles: np.ndarray,
    window: Window | tuple[int, int, int, int],
) -> Fragments:
    """Flat rasterisation of 2D triangles (e.g. a UV layout in texel coordinates).

    points: ``(N, 2)`` float, pixels of the target image (centre of pixel (i, j) at (j, i)).
    triangles: ``(T, 3)`` int. Overlaps resolve to the larger triangle id; depth is 1.
    Barycentrics are affine (exact for a UV chart, where the surface map is affine).
    """
    win = as_window(window)
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(triangles, dtype=np.int64)
    keep = np.ones(len(f), dtype=bool)
    ones = np.ones(len(p), dtype=np.float64)
    return _raster(p[:, 0] - win.x0, p[:, 1] - win.y0, ones, f, keep, win, False, False)


def coverage_count(
    vertices: np.ndarray,
    triangles: np.ndarray,
    camera: Any,
    window: Window | tuple[int, int, int, int],
    *,
    near: float = 1e-3,
    cull_backfaces: bool = False,
) -> np.ndarray:
    """``(H, W) int32``: how many triangles cover each pixel (before depth testing).

    A diagnostic for the fill rule: on a surface seen once, every inside pixel counts 1.
    """
    win = as_window(window)
    px, py, inv_z, f, keep = _camera_setup(vertices, triangles, camera, win, near)
    s = _setup(px, py, inv_z, f, keep, win.shape, cull_backfaces)
    k, row, lo, hi = _spans(s, win.width)
    pix, _, _ = _fragments_of_spans(s, k, row, lo, hi, win.width)
    counts = np.bincount(pix, minlength=win.width * win.height)
    return counts.astype(np.int32).reshape(win.shape)
