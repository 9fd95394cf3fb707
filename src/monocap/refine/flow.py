"""Flow targets for the texture-consistency term (the paper's eq. 12-13), pure functions.

The flow runs from the *synthetic image* (frame i+1's fitted mesh rendered with frame i's
texture) to the real frame i+1, on the person's crop only. Its value at each visible
projected vertex gives the vertex's target ``v' = v + f(v)``. A forward-backward check
drops vertices where the flow is not self-consistent (occlusion edges, textureless skin),
and the photometric residual after warping says whether tracking still holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from monocap.render import Window, as_window


@dataclass(frozen=True)
class FlowSettings:
    """Farneback parameters (OpenCV's names) and the plausibility limits."""

    pyr_scale: float = 0.5
    levels: int = 3
    winsize: int = 15
    iterations: int = 3
    poly_n: int = 5
    poly_sigma: float = 1.1
    fb_tolerance_px: float = 1.0  # forward-backward disagreement allowed, image pixels
    # Crops are scaled to at most this many pixels on their long side before the flow: a
    # person 560 px tall costs a third of the time at a small loss in target precision.
    max_side: int = 320
    max_flow_fraction: float = 0.15  # median flow larger than this x box size: tracking lost
    # Mean |warped - synthetic| over the synthetic image's own mean absolute deviation:
    # 0.05-0.5 when tracking holds (resampled textures blur), 0.9 or more after a cut.
    max_photometric_ratio: float = 0.7
    min_valid_fraction: float = 0.3  # fewer self-consistent vertices than this: tracking lost


@dataclass(frozen=True)
class FlowTargets:
    """Targets of the tracked vertices, in image pixels.

    ``targets`` ``(N, 2) float64``; ``valid`` ``(N,) bool`` (inside the crop and passing the
    forward-backward check); ``median_flow`` px; ``photometric`` mean absolute grey-level
    difference between the synthetic image and the frame warped back by the flow, on
    the rendered pixels, and ``photometric_ratio`` the same over the synthetic image's mean
    absolute deviation there; ``plausible`` whether tracking holds (see :class:`FlowSettings`).
    """

    targets: np.ndarray
    valid: np.ndarray
    median_flow: float
    photometric: float
    photometric_ratio: float
    plausible: bool


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def farneback(src: np.ndarray, dst: np.ndarray, s: FlowSettings) -> np.ndarray:
    """Dense flow ``(H, W, 2) float32`` from grey ``src`` to grey ``dst`` (same size)."""
    return cv2.calcOpticalFlowFarneback(
        src,
        dst,
        None,
        s.pyr_scale,
        s.levels,
        s.winsize,
        s.iterations,
        s.poly_n,
        s.poly_sigma,
        0,
    )


def sample(field: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear lookup of ``field`` ``(H, W, C)`` at ``xy`` ``(N, 2)`` pixel coordinates."""
    h, w = field.shape[:2]
    x = np.clip(xy[:, 0], 0, w - 1.000001)
    y = np.clip(xy[:, 1], 0, h - 1.000001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    f = field.reshape(h, w, -1)
    top = f[y0, x0] * (1 - fx) + f[y0, x0 + 1] * fx
    bottom = f[y0 + 1, x0] * (1 - fx) + f[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def flow_targets(
    synthetic: np.ndarray,
    image: np.ndarray,
    rendered: np.ndarray,
    window: Window | tuple[int, int, int, int],
    points: np.ndarray,
    settings: FlowSettings | None = None,
) -> FlowTargets:
    """Flow targets of ``points`` ``(N, 2)`` (image px) from ``synthetic`` to ``image``.

    ``synthetic`` and ``image`` are ``(H, W, 3) uint8`` frames of the same size;
    ``rendered`` ``(H, W) bool`` marks the pixels the mesh covers in ``synthetic``;
    ``window`` (a :class:`Window`, or ``(x0, y0, width, height)``) is the person's crop;
    it is clipped to the image.
    """
    s = settings or FlowSettings()
    win = as_window(window)
    h, w = image.shape[:2]
    x0, y0 = max(win.x0, 0), max(win.y0, 0)
    x1, y1 = min(win.x0 + win.width, w), min(win.y0 + win.height, h)
    n = len(points)
    if x1 - x0 < 8 or y1 - y0 < 8 or n == 0:
        inf = float("inf")
        return FlowTargets(np.array(points, float), np.zeros(n, bool), 0.0, inf, inf, False)
    # The flow runs on the crop scaled to at most max_side pixels ("work" pixels).
    scale = min(1.0, s.max_side / max(x1 - x0, y1 - y0))
    a, b = _grey(synthetic)[y0:y1, x0:x1], _grey(image)[y0:y1, x0:x1]
    mask = rendered[y0:y1, x0:x1]
    if scale < 1.0:
        size = (max(round((x1 - x0) * scale), 8), max(round((y1 - y0) * scale), 8))
        a = cv2.resize(a, size, interpolation=cv2.INTER_AREA)
        b = cv2.resize(b, size, interpolation=cv2.INTER_AREA)
        mask = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    fwd = farneback(a, b, s)
    bwd = farneback(b, a, s)
    local = (np.asarray(points, float) - (x0, y0)) * scale
    hw, ww = a.shape
    inside = (local[:, 0] >= 0) & (local[:, 0] <= ww - 1) & (local[:, 1] >= 0)
    inside &= local[:, 1] <= hw - 1
    f = sample(fwd, local)
    back = sample(bwd, local + f)
    consistent = np.linalg.norm(f + back, axis=1) <= s.fb_tolerance_px * scale
    valid = inside & consistent
    f = f / scale  # back to image pixels
    targets = np.asarray(points, float) + f
    # Warp the frame back onto the synthetic image's pixels and compare where the mesh is.
    gy, gx = np.mgrid[0:hw, 0:ww].astype(np.float32)
    warped = cv2.remap(
        b, gx + fwd[..., 0], gy + fwd[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    diff = np.abs(warped.astype(np.float32) - a.astype(np.float32))
    photometric, ratio = float("inf"), float("inf")
    if mask.any():
        photometric = float(diff[mask].mean())
        spread = float(np.abs(a[mask] - a[mask].mean()).mean())
        ratio = photometric / max(spread, 1.0)
    median_flow = float(np.median(np.linalg.norm(f[inside], axis=1))) if inside.any() else 0.0
    box = float(max(x1 - x0, y1 - y0))
    plausible = (
        valid.mean() >= s.min_valid_fraction
        and median_flow <= s.max_flow_fraction * box
        and ratio <= s.max_photometric_ratio
    )
    return FlowTargets(targets, valid, median_flow, photometric, ratio, bool(plausible))
