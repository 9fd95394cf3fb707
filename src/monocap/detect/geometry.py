"""Rotated regions of interest and the affine maps between image, crop and map pixels (pure).

All 2D coordinates are OpenCV pixel coordinates: pixel (0, 0) has its centre at (0, 0), x to
the right, y down. A :class:`Roi` is a rotated rectangle in the image; a crop of it is an
``N x N`` (or ``W x H``) tensor whose pixels tile the rectangle, so a crop pixel with centre
``c`` sits at ``(c + 0.5) / N - 0.5`` of the rectangle's width from its centre. The same
holds for the 46 x 46 maps of a 368 crop at stride 8 (a map pixel covers 8 x 8 crop pixels),
so one :func:`crop_to_image` affine, built for N = 46, takes map pixels to image pixels.

``angle`` follows MediaPipe's NormalizedRect: radians, positive turns the rectangle clockwise
on screen (y is down). ``flip`` mirrors the crop left-right (the right hand is fed to a
left-hand network that way); points read from a flipped crop map back unmirrored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Roi:
    """A rotated rectangle in image pixels: centre, size (width, height) and angle."""

    cx: float
    cy: float
    width: float
    height: float
    angle: float = 0.0

    def as_array(self) -> np.ndarray:
        """``(5,) float32``: cx, cy, width, height (pixels), angle (radians)."""
        return np.array([self.cx, self.cy, self.width, self.height, self.angle], np.float32)

    @staticmethod
    def from_array(a: np.ndarray) -> Roi:
        a = np.asarray(a, dtype=np.float64).reshape(5)
        return Roi(*(float(v) for v in a))

    def corners(self) -> np.ndarray:
        """``(4, 2) float64`` image pixels, clockwise from the top-left of the crop."""
        m = crop_to_image(self, 1, 1, letterbox=False)
        unit = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
        return apply_affine(m, unit)


def normalize_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return float(a - 2 * math.pi * math.floor((a + math.pi) / (2 * math.pi)))


def roi_from_alignment(center: np.ndarray, scale_point: np.ndarray, target_angle: float) -> Roi:
    """MediaPipe's AlignmentPointsRects: a square around ``center`` of side 2 |scale - center|.

    The rotation turns the vector center -> scale_point onto ``target_angle`` (radians,
    measured counter-clockwise on screen, so pi/2 is "up"): an upright person (hips to
    shoulders pointing up) gives angle 0.
    """
    c = np.asarray(center, dtype=np.float64)
    s = np.asarray(scale_point, dtype=np.float64)
    size = 2.0 * float(np.hypot(*(s - c)))
    angle = normalize_angle(target_angle - math.atan2(-(s[1] - c[1]), s[0] - c[0]))
    return Roi(float(c[0]), float(c[1]), size, size, angle)


def transform_roi(
    roi: Roi,
    scale: float = 1.0,
    shift_x: float = 0.0,
    shift_y: float = 0.0,
    square_long: bool = True,
) -> Roi:
    """MediaPipe's RectTransformation: shift (fractions of the size, in the rect's own axes),
    then make square on the long side, then scale."""
    c, s = math.cos(roi.angle), math.sin(roi.angle)
    dx, dy = shift_x * roi.width, shift_y * roi.height
    cx = roi.cx + c * dx - s * dy
    cy = roi.cy + s * dx + c * dy
    w, h = roi.width, roi.height
    if square_long:
        w = h = max(w, h)
    return Roi(cx, cy, w * scale, h * scale, roi.angle)


def crop_to_image(
    roi: Roi, out_w: int, out_h: int, flip: bool = False, letterbox: bool = True
) -> np.ndarray:
    """``(2, 3) float64`` affine from crop pixels (``out_w x out_h``) to image pixels.

    With ``letterbox`` the rectangle is first grown on its short side to the crop's aspect
    ratio (MediaPipe's keep_aspect_ratio), so the image is never stretched.
    """
    w, h = roi.width, roi.height
    if letterbox:
        aspect = out_w / out_h
        if w / h > aspect:
            h = w / aspect
        else:
            w = h * aspect
    rot = np.array(
        [[math.cos(roi.angle), -math.sin(roi.angle)], [math.sin(roi.angle), math.cos(roi.angle)]]
    )
    sx, sy = w / out_w, h / out_h
    ox = -w / 2
    if flip:
        sx, ox = -sx, w / 2
    # Rectangle coordinates u = (col + 0.5) * sx + ox, v likewise; image = centre + R (u, v).
    lin = rot @ np.diag([sx, sy])
    t = np.array([roi.cx, roi.cy]) + rot @ np.array([0.5 * sx + ox, 0.5 * sy - h / 2])
    return np.hstack([lin, t[:, None]])


def invert_affine(m: np.ndarray) -> np.ndarray:
    """Inverse of a ``(2, 3)`` affine."""
    lin = m[:, :2]
    inv = np.linalg.inv(lin)
    return np.hstack([inv, -(inv @ m[:, 2:])])


def compose_affine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The affine ``a o b`` (apply b, then a)."""
    return np.hstack([a[:, :2] @ b[:, :2], a[:, :2] @ b[:, 2:] + a[:, 2:]])


def apply_affine(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a ``(2, 3)`` affine to ``(N, 2)`` points."""
    pts = np.asarray(pts, dtype=np.float64)
    return pts @ m[:, :2].T + m[:, 2]


def crop_image(
    image: np.ndarray, roi: Roi, out_w: int, out_h: int, flip: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Warp the ROI of ``image`` to an ``out_h x out_w`` crop, zero outside the image.

    Returns the crop (same dtype and channels as ``image``) and the ``(2, 3)`` crop-to-image
    affine.
    """
    m = crop_to_image(roi, out_w, out_h, flip=flip)
    crop = cv2.warpAffine(
        image,
        m,
        (out_w, out_h),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    return crop, m


def roi_iou(a: Roi, b: Roi) -> float:
    """Intersection over union of two rotated rectangles (0 when either is empty)."""
    if min(a.width, a.height, b.width, b.height) <= 0:
        return 0.0
    pa = a.corners().astype(np.float32)
    pb = b.corners().astype(np.float32)
    inter, _ = cv2.intersectConvexConvex(pa, pb)
    union = a.width * a.height + b.width * b.height - inter
    return float(inter / union) if union > 0 else 0.0


def ray_rotation(u: float, v: float, k: np.ndarray) -> np.ndarray:
    """``(3, 3)`` rotation taking the optical axis (0, 0, 1) onto the ray through pixel (u, v).

    Applied to 3D points given in a virtual camera that looks straight at (u, v) (as a crop's
    network sees it), it turns them into the real camera's coordinates: the smallest rotation
    between the two axes (Rodrigues).
    """
    ray = np.linalg.solve(k, np.array([u, v, 1.0]))
    ray /= np.linalg.norm(ray)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, ray)
    sin = float(np.linalg.norm(axis))
    cos = float(ray @ z)
    if sin < 1e-12:
        return np.eye(3)
    axis /= sin
    ax = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + sin * ax + (1 - cos) * (ax @ ax)


def rotation_z(angle: float) -> np.ndarray:
    """``(3, 3)`` rotation by ``angle`` about z (clockwise on screen, as a Roi's angle)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
