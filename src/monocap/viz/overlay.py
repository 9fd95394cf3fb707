"""Overlays: the fitted mesh shaded over a frame, a side view, and keypoint dots.

Pure functions on arrays (frames are ``(H, W, 3) uint8`` BGR as OpenCV decodes them); the
software rasteriser of :mod:`monocap.render` does the drawing, so no display or GPU is
needed. ``monocap render`` (:mod:`monocap.cli.render`) strings them together per frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from monocap.render import (
    composite,
    crop_window,
    project_points,
    rasterize,
    shade_lambert,
    vertex_normals,
)

# Frames are BGR. The mesh colour is in [0, 1] (shading), a light blue; keypoint colours
# are 0-255 (OpenCV drawing), one per group, left green and right red as in OpenPose.
MESH_BGR = (0.95, 0.78, 0.55)
GROUP_BGR: dict[str, tuple[int, int, int]] = {
    "body": (0, 215, 255),
    "L_hand": (80, 220, 80),
    "R_hand": (60, 60, 235),
    "L_foot": (80, 220, 80),
    "R_foot": (60, 60, 235),
    "face": (255, 140, 200),
}
# With several people each track has its own mesh colour (BGR, [0, 1]), by track id.
PERSON_BGR: tuple[tuple[float, float, float], ...] = (
    MESH_BGR,
    (0.45, 0.75, 0.98),  # orange
    (0.55, 0.92, 0.55),  # green
    (0.85, 0.55, 0.90),  # violet
    (0.50, 0.90, 0.95),  # yellow
    (0.95, 0.95, 0.55),  # cyan
    (0.60, 0.60, 0.95),  # red
    (0.80, 0.80, 0.80),  # grey
)
# Light travelling forward and a little down: lit from above-front, like a studio key light.
LIGHT_DIR = (0.0, 0.35, 1.0)
SIDE_BACKGROUND = 48  # grey level of the side-view panel


@dataclass(frozen=True)
class OverlayStyle:
    """How a mesh is drawn: colour (BGR, [0, 1]) and opacity over the frame."""

    color: tuple[float, float, float] = MESH_BGR
    opacity: float = 0.7
    keypoint_radius: int = 2


def draw_mesh(
    frame: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    camera,
    style: OverlayStyle | None = None,
) -> np.ndarray:
    """A copy of ``frame`` with the mesh (V, 3) camera metres shaded and blended over it.

    Only the mesh's bounding box in the image is rasterised; a mesh behind the camera or
    outside the frame leaves the frame unchanged.
    """
    style = OverlayStyle() if style is None else style
    v = np.asarray(vertices, np.float64)
    in_front = v[:, 2] > 1e-3
    if not in_front.any():
        return frame.copy()
    h, w = frame.shape[:2]
    window = crop_window(project_points(v[in_front], camera), (w, h), margin=2)
    frags = rasterize(v, faces, camera, window, cull_backfaces=True)
    if not frags.mask.any():
        return frame.copy()
    shaded = shade_lambert(frags, faces, vertex_normals(v, faces), style.color, light_dir=LIGHT_DIR)
    return composite(frame, shaded, opacity=style.opacity, scale=255.0)


def side_view_vertices(vertices: np.ndarray, angle: float = np.pi / 2) -> np.ndarray:
    """The mesh turned by ``angle`` about the camera's vertical axis through its centre.

    At +90 degrees a subject facing the camera turns to face the image's left and shows its
    left side: what a second camera at the subject's left would see. Depth errors, which
    the frame hides, show up there as leaning or stretched limbs.
    """
    v = np.asarray(vertices, np.float64)
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return (v - centre) @ rot.T + centre


def side_panel(
    vertices: np.ndarray,
    faces: np.ndarray,
    camera,
    size: tuple[int, int],
    style: OverlayStyle | None = None,
) -> np.ndarray:
    """A ``(H, W, 3) uint8`` panel of the side view, the whole body centred in it.

    The turned mesh keeps its depth, so it has the size it has in the frame, unless it
    would not fit (a body cut off by the frame's edge): then it moves back until it does.
    """
    style = OverlayStyle(style.color if style else MESH_BGR, opacity=1.0)
    w, h = size
    turned = side_view_vertices(vertices)
    fx, fy, cx, cy = _intrinsics(camera)
    centre = 0.5 * (turned.min(axis=0) + turned.max(axis=0))
    ext = np.ptp(turned, axis=0)
    # Depth at which the box fills at most 90% of the panel, its near face included.
    fits = max(fy * ext[1] / (0.9 * h), fx * ext[0] / (0.9 * w)) + ext[2] / 2
    depth = max(float(centre[2]), fits)
    # Put the box centre on the ray through the panel's centre at that depth.
    shift = np.array(
        [
            -centre[0] + (w / 2 - cx) * depth / fx,
            -centre[1] + (h / 2 - cy) * depth / fy,
            depth - centre[2],
        ]
    )
    panel = np.full((h, w, 3), SIDE_BACKGROUND, np.uint8)
    return draw_mesh(panel, turned + shift, faces, (fx, fy, cx, cy), style)


def draw_keypoints(
    frame: np.ndarray,
    groups: Mapping[str, np.ndarray],
    rings: Mapping[str, np.ndarray] | None = None,
    radius: int = 2,
) -> np.ndarray:
    """A copy of ``frame`` with dots at ``groups[name]`` (K, 2) pixels (the model's points)
    and, when given, rings at ``rings[name]`` (K, 2) (the detections); nan points skipped."""
    out = frame.copy()
    for marks, filled in ((rings or {}, False), (groups, True)):
        for name, uv in marks.items():
            color = GROUP_BGR.get(name, (255, 255, 255))
            for x, y in np.asarray(uv, np.float64).reshape(-1, 2):
                if not (np.isfinite(x) and np.isfinite(y)):
                    continue
                centre = (int(round(x)), int(round(y)))
                if filled:
                    cv2.circle(out, centre, radius, color, -1, cv2.LINE_AA)
                else:
                    cv2.circle(out, centre, radius + 2, color, 1, cv2.LINE_AA)
    return out


def label(frame: np.ndarray, text: str) -> np.ndarray:
    """A copy of ``frame`` with ``text`` in its top-left corner (frame number, "no result")."""
    out = frame.copy()
    scale = max(0.35, frame.shape[0] / 900.0)
    org = (6, int(8 + 18 * scale))
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def person_color(person: int) -> tuple[float, float, float]:
    """The mesh colour of track ``person`` (BGR, [0, 1]): :data:`PERSON_BGR`, cycled."""
    return PERSON_BGR[int(person) % len(PERSON_BGR)]


def tag(
    frame: np.ndarray, text: str, at: tuple[float, float], color: tuple[float, float, float]
) -> np.ndarray:
    """A copy of ``frame`` with ``text`` centred above the pixel ``at`` (x, y), in ``color``
    (BGR, [0, 1]) on a dark outline: a person's track number over its head."""
    out = frame.copy()
    scale = max(0.5, frame.shape[0] / 700.0)
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 2)
    x = int(np.clip(at[0] - w / 2, 0, max(frame.shape[1] - w, 0)))
    y = int(np.clip(at[1] - 6, h + 2, frame.shape[0] - 2))
    bgr = tuple(int(round(255 * c)) for c in color)
    cv2.putText(out, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(out, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, bgr, 2, cv2.LINE_AA)
    return out


def compose(frame: np.ndarray, side: np.ndarray | None) -> np.ndarray:
    """The frame, with the side panel to its right when there is one: ``(H, W or 2W, 3)``."""
    return frame if side is None else np.concatenate([frame, side], axis=1)


def _intrinsics(camera) -> tuple[float, float, float, float]:
    if hasattr(camera, "fx"):
        return float(camera.fx), float(camera.fy), float(camera.cx), float(camera.cy)
    fx, fy, cx, cy = camera
    return float(fx), float(fy), float(cx), float(cy)
