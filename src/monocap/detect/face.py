"""Pre- and post-processing of the default face network (MediaPipe face mesh, 468 points).

The face region comes from the pose's face landmarks when the face is not tracked, and from
the previous frame's mesh otherwise (MediaPipe's face_landmark_landmarks_to_roi: the box of
the mesh in the axes of the eye line, x1.5). Pure functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monocap.detect.blazepose import sigmoid, to_rgb_tensor
from monocap.detect.geometry import Roi, apply_affine, crop_image, normalize_angle, transform_roi

LANDMARK_SIZE = 192
NUM_MESH = 468
MESH_ROI_SCALE = 1.5
# Pose-based region: side = POSE_ROI_EARS x ear-to-ear distance, or POSE_ROI_EYE_MOUTH x the
# eye-to-mouth distance when the head is turned (ears close together in the image). Chosen
# so the region matches the mesh-based one on frontal faces (see tests/detect).
POSE_ROI_EARS = 2.2
POSE_ROI_EYE_MOUTH = 4.2
POSE_ROI_EYE_WEIGHT = 0.75  # region centre between eyes (1) and mouth (0): the mesh has a brow
_R_EYE_OUTER, _L_EYE_OUTER = 33, 263  # mesh indices defining the eye line


def _level_angle(start: np.ndarray, end: np.ndarray) -> float:
    """Roi angle that makes start -> end horizontal (pointing right) in the crop."""
    return normalize_angle(-math.atan2(-(end[1] - start[1]), end[0] - start[0]))


def roi_from_pose(pose_xy: np.ndarray) -> Roi:
    """Face region from BlazePose landmarks ``(33, 2)`` image pixels (0 nose, 2/5 left/right
    eye, 7/8 ears, 9/10 mouth)."""
    p = np.asarray(pose_xy, dtype=np.float64)
    eyes = (p[2] + p[5]) / 2
    mouth = (p[9] + p[10]) / 2
    centre = POSE_ROI_EYE_WEIGHT * eyes + (1 - POSE_ROI_EYE_WEIGHT) * mouth
    size = max(
        POSE_ROI_EARS * float(np.hypot(*(p[7] - p[8]))),
        POSE_ROI_EYE_MOUTH * float(np.hypot(*(eyes - mouth))),
    )
    return Roi(float(centre[0]), float(centre[1]), size, size, _level_angle(p[5], p[2]))


def roi_from_mesh(mesh_xy: np.ndarray) -> Roi:
    """Next frame's face region from this frame's mesh ``(468, 2)`` image pixels."""
    pts = np.asarray(mesh_xy, dtype=np.float64)
    angle = _level_angle(pts[_R_EYE_OUTER], pts[_L_EYE_OUTER])
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    local = pts @ rot
    lo, hi = local.min(0), local.max(0)
    centre = rot @ ((lo + hi) / 2)
    raw = Roi(float(centre[0]), float(centre[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1]), angle)
    return transform_roi(raw, scale=MESH_ROI_SCALE)


def landmark_input(image: np.ndarray, roi: Roi) -> tuple[np.ndarray, np.ndarray]:
    """192 x 192 tensor in [0, 1] of the face crop, and its crop-to-image affine."""
    crop, m = crop_image(image, roi, LANDMARK_SIZE, LANDMARK_SIZE)
    return to_rgb_tensor(crop, 0.0, 1.0), m


@dataclass(frozen=True)
class FaceMesh:
    """``xy (468, 2) float32`` image pixels, ``depth (468,)`` relative z in image pixels,
    ``score`` face presence probability."""

    xy: np.ndarray
    depth: np.ndarray
    score: float


def decode_landmarks(mesh: np.ndarray, flag: np.ndarray, crop_to_image: np.ndarray) -> FaceMesh:
    """Face network outputs ``(1, 1, 1, 1404)`` and the presence logit ``(1, 1, 1, 1)``."""
    raw = np.asarray(mesh, dtype=np.float64).reshape(NUM_MESH, 3)
    xy = apply_affine(crop_to_image, raw[:, :2] - 0.5)
    scale = float(np.linalg.norm(crop_to_image[:, 0]))
    score = float(sigmoid(np.asarray(flag).reshape(-1)[0]))
    return FaceMesh(xy.astype(np.float32), (raw[:, 2] * scale).astype(np.float32), score)
