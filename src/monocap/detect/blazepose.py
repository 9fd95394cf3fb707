"""Pre- and post-processing of the default body networks (BlazePose detector + landmarks).

Pure functions between images, tensors and image-pixel results, written after MediaPipe's
pose graphs (pose_detection_cpu, pose_detection_to_roi, pose_landmark_by_roi,
tensors_to_pose_landmarks, pose_landmarks_to_roi); the numbers below are those graphs'
options. The networks themselves are run by :mod:`monocap.detect.networks`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from monocap.detect import anchors as anc
from monocap.detect.geometry import (
    Roi,
    apply_affine,
    crop_image,
    roi_from_alignment,
    rotation_z,
    transform_roi,
)

DETECTOR_SIZE = 224
LANDMARK_SIZE = 256
HEATMAP_SIZE = 64
NUM_LANDMARKS = 39  # 33 pose landmarks + 6 auxiliary (33: hip centre, 34: body scale point)
NUM_POSE = 33
ROI_SCALE = 1.25  # margin the landmark model was trained with (full-body BlazePose)
REFINE_KERNEL = 7
REFINE_MIN_CONFIDENCE = 0.5
_ANCHORS = anc.ssd_anchors(anc.POSE_ANCHORS)
_CELLS = np.arange(HEATMAP_SIZE)  # int64, as np.mgrid gives


def sigmoid(x: np.ndarray) -> np.ndarray:
    # float32 keeps the 64 x 64 x 39 heatmap cheap; exp(80) still fits in it.
    x = np.asarray(x)
    x = x.astype(np.float32) if x.dtype != np.float64 else x
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80, 80)))


def to_rgb_tensor(crop_bgr: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``(H, W, 3) uint8`` BGR crop -> ``(1, H, W, 3) float32`` RGB scaled to [lo, hi]."""
    rgb = cv2.cvtColor(crop_bgr, cv2.COLOR_BGR2RGB).astype(np.float32)
    return (rgb * ((hi - lo) / 255.0) + lo)[None]


@dataclass(frozen=True)
class PersonDetection:
    """One detected person in image pixels: ``box (4,)`` x0, y0, x1, y1 (of the face),
    ``keypoints (4, 2)`` (mid-hip, body scale point, mid-shoulder, upper-body point), score."""

    box: np.ndarray
    keypoints: np.ndarray
    score: float


def detector_input(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Letterboxed 224 x 224 tensor in [-1, 1] of the whole frame, and its crop-to-image
    affine."""
    h, w = image.shape[:2]
    roi = Roi((w - 1) / 2, (h - 1) / 2, float(w), float(h), 0.0)
    crop, m = crop_image(image, roi, DETECTOR_SIZE, DETECTOR_SIZE)
    return to_rgb_tensor(crop, -1.0, 1.0), m


def decode_detections(
    raw_boxes: np.ndarray, raw_scores: np.ndarray, crop_to_image: np.ndarray, min_score: float
) -> list[PersonDetection]:
    """Detector outputs ``(1, 2254, 12)`` and ``(1, 2254, 1)`` -> people, best first."""
    dets = anc.decode(raw_boxes, raw_scores, _ANCHORS, DETECTOR_SIZE, anc.POSE_KEYPOINTS, min_score)
    dets = anc.weighted_nms(dets)
    people = []
    for b, k, s in zip(dets.boxes, dets.keypoints, dets.scores, strict=True):
        # Normalised tensor coordinates -> tensor pixels (centre convention) -> image.
        corners = apply_affine(crop_to_image, b.reshape(2, 2) * DETECTOR_SIZE - 0.5)
        kps = apply_affine(crop_to_image, k * DETECTOR_SIZE - 0.5)
        people.append(
            PersonDetection(corners.reshape(4).astype(np.float32), kps.astype(np.float32), float(s))
        )
    return people


def roi_from_detection(person: PersonDetection) -> Roi:
    """The body crop for a detection: square on hips -> scale point, upright, x1.25."""
    raw = roi_from_alignment(person.keypoints[0], person.keypoints[1], math.pi / 2)
    return transform_roi(raw, scale=ROI_SCALE)


def roi_from_landmarks(xy: np.ndarray) -> Roi:
    """The next frame's body crop from this frame's landmarks ``(39, 2)`` image pixels
    (the auxiliary hip-centre and scale points 33, 34)."""
    raw = roi_from_alignment(xy[33], xy[34], math.pi / 2)
    return transform_roi(raw, scale=ROI_SCALE)


def landmark_input(image: np.ndarray, roi: Roi) -> tuple[np.ndarray, np.ndarray]:
    """256 x 256 tensor in [0, 1] of the body crop, and its crop-to-image affine."""
    crop, m = crop_image(image, roi, LANDMARK_SIZE, LANDMARK_SIZE)
    return to_rgb_tensor(crop, 0.0, 1.0), m


@dataclass(frozen=True)
class PoseLandmarks:
    """Decoded landmark-network output for one person.

    xy: ``(39, 2) float32`` image pixels (after heatmap refinement); depth: ``(39,)``
    MediaPipe's relative z in image pixels (smaller is nearer); visibility, presence:
    ``(39,)`` probabilities; world: ``(33, 3) float32`` metres around the hip centre in the
    crop's virtual camera (x right, y down, z forward), the crop rotation already undone;
    heatmap: ``(39, 64, 64) float32`` sigmoid confidence over the crop; score: pose flag.
    """

    xy: np.ndarray
    depth: np.ndarray
    visibility: np.ndarray
    presence: np.ndarray
    world: np.ndarray
    heatmap: np.ndarray
    score: float


def refine_from_heatmap(uv: np.ndarray, heatmap: np.ndarray) -> np.ndarray:
    """MediaPipe's RefineLandmarksFromHeatmap: confidence-weighted mean of heatmap cells in a
    7 x 7 window around each landmark, where the window's best cell reaches 0.5.

    uv: ``(K, 2)`` normalised crop coordinates; heatmap: ``(K, h, w)`` sigmoid confidence.
    Returns refined ``(K, 2)`` normalised coordinates.
    """
    k, hh, ww = heatmap.shape
    out = uv.copy()
    r = REFINE_KERNEL // 2
    for j in range(k):
        cx, cy = int(uv[j, 0] * ww), int(uv[j, 1] * hh)
        if not (0 <= cx < ww and 0 <= cy < hh):
            continue
        y0, y1, x0, x1 = max(cy - r, 0), min(cy + r + 1, hh), max(cx - r, 0), min(cx + r + 1, ww)
        win = heatmap[j, y0:y1, x0:x1]
        if win.max() < REFINE_MIN_CONFIDENCE or win.sum() <= 0:
            continue
        # Cell centres as broadcast rows and columns: the same products as full grids.
        xs, ys = _CELLS[None, x0:x1], _CELLS[y0:y1, None]
        total = win.sum()
        out[j] = [((xs + 0.5) * win).sum() / total / ww, ((ys + 0.5) * win).sum() / total / hh]
    return out


def decode_landmarks(
    landmarks: np.ndarray,
    flag: np.ndarray,
    heatmap: np.ndarray,
    world: np.ndarray,
    crop_to_image: np.ndarray,
    roi: Roi,
) -> PoseLandmarks:
    """Landmark outputs ``(1, 195)``, ``(1, 1)``, ``(1, 64, 64, 39)``, ``(1, 117)`` -> image.

    The flag is already a probability in this model; visibility and presence are logits.
    """
    raw = np.asarray(landmarks, dtype=np.float32).reshape(NUM_LANDMARKS, 5)
    hm = sigmoid(np.asarray(heatmap).reshape(HEATMAP_SIZE, HEATMAP_SIZE, -1)).astype(np.float32)
    hm = np.ascontiguousarray(hm.transpose(2, 0, 1))
    uv = refine_from_heatmap(raw[:, :2] / LANDMARK_SIZE, hm)
    xy = apply_affine(crop_to_image, uv * LANDMARK_SIZE - 0.5)
    scale = float(np.linalg.norm(crop_to_image[:, 0]))  # image pixels per crop pixel
    w3 = np.asarray(world, dtype=np.float32).reshape(NUM_LANDMARKS, 3)[:NUM_POSE]
    # The crop was rotated by roi.angle; turning the world points by it undoes that, as
    # MediaPipe's WorldLandmarkProjection does.
    w3 = w3 @ rotation_z(roi.angle).T
    return PoseLandmarks(
        xy=xy.astype(np.float32),
        depth=(raw[:, 2] * scale).astype(np.float32),
        visibility=sigmoid(raw[:, 3]).astype(np.float32),
        presence=sigmoid(raw[:, 4]).astype(np.float32),
        world=w3.astype(np.float32),
        heatmap=hm,
        score=float(np.asarray(flag).reshape(-1)[0]),
    )
