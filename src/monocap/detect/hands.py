"""Pre- and post-processing of the default hand networks (hand_recrop + hand landmarks).

After MediaPipe's holistic hand graphs (hand_landmarks_from_pose, hand_recrop_by_roi,
hand_landmarks_to_roi): the hand region starts from the pose's wrist, pinky and index
landmarks, is refined by the re-crop network, and while the hand is tracked comes from the
previous frame's hand landmarks. Pure functions; networks run in
:mod:`monocap.detect.networks`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monocap.detect.blazepose import to_rgb_tensor
from monocap.detect.geometry import (
    Roi,
    apply_affine,
    crop_image,
    normalize_angle,
    roi_from_alignment,
    rotation_z,
    transform_roi,
)

RECROP_SIZE = 256
LANDMARK_SIZE = 224
NUM_LANDMARKS = 21
POSE_ROI_SCALE = 2.7  # hand ROI from pose landmarks: size = 2.7 x 2 |wrist - middle|
POSE_ROI_SHIFT = -0.1
LANDMARK_ROI_SCALE = 2.0
LANDMARK_ROI_SHIFT = -0.1
RECROP_SHIFT = -0.1
# BlazePose landmark indices of (wrist, pinky, index) for the subject's left and right hand.
POSE_HAND_LANDMARKS = {"L": (15, 17, 19), "R": (16, 18, 20)}
_ROI_SUBSET = np.array([0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18])  # palm and lower fingers


def _up_angle(start: np.ndarray, end: np.ndarray) -> float:
    """Roi angle that makes start -> end point up in the crop."""
    return normalize_angle(math.pi / 2 - math.atan2(-(end[1] - start[1]), end[0] - start[0]))


def roi_from_pose(wrist: np.ndarray, pinky: np.ndarray, index: np.ndarray) -> Roi:
    """Hand search region from three pose landmarks (image pixels): centred on an estimated
    middle-finger knuckle, rotated so wrist -> knuckle points up."""
    middle = (2.0 * np.asarray(index, float) + np.asarray(pinky, float)) / 3.0
    wrist = np.asarray(wrist, float)
    size = 2.0 * float(np.hypot(*(middle - wrist)))
    angle = _up_angle(wrist, middle)
    raw = Roi(float(middle[0]), float(middle[1]), size, size, angle)
    return transform_roi(raw, scale=POSE_ROI_SCALE, shift_y=POSE_ROI_SHIFT)


def recrop_input(image: np.ndarray, roi: Roi) -> tuple[np.ndarray, np.ndarray]:
    """256 x 256 tensor in [0, 1] for the re-crop network, and its crop-to-image affine."""
    crop, m = crop_image(image, roi, RECROP_SIZE, RECROP_SIZE)
    return to_rgb_tensor(crop, 0.0, 1.0), m


def decode_recrop(output: np.ndarray, crop_to_image: np.ndarray) -> Roi:
    """Re-crop output ``(1, 1, 1, 4)`` (centre and scale point, crop pixels) -> hand ROI."""
    pts = np.asarray(output, dtype=np.float64).reshape(2, 2)
    img = apply_affine(crop_to_image, pts - 0.5)
    raw = roi_from_alignment(img[0], img[1], -math.pi / 2)
    return transform_roi(raw, scale=1.0, shift_y=RECROP_SHIFT)


def landmark_input(image: np.ndarray, roi: Roi, flip: bool) -> tuple[np.ndarray, np.ndarray]:
    """224 x 224 tensor in [0, 1] of the hand crop (mirrored for a right hand fed to a
    left-hand network), and its crop-to-image affine."""
    crop, m = crop_image(image, roi, LANDMARK_SIZE, LANDMARK_SIZE, flip=flip)
    return to_rgb_tensor(crop, 0.0, 1.0), m


@dataclass(frozen=True)
class HandLandmarks:
    """One hand: ``xy (21, 2) float32`` image pixels, ``world (21, 3) float32`` metres in the
    crop's virtual camera (mirror and rotation undone), ``score`` presence probability,
    ``handedness`` the network's "Right" probability for the unmirrored crop (MediaPipe's
    labels assume a selfie-mirrored image, so on a plain photo a high value means the
    subject's left hand; diagnostic only, the side comes from the pose)."""

    xy: np.ndarray
    world: np.ndarray
    score: float
    handedness: float


def decode_landmarks(
    landmarks: np.ndarray,
    flag: np.ndarray,
    handedness: np.ndarray,
    world: np.ndarray,
    crop_to_image: np.ndarray,
    roi: Roi,
    flipped: bool,
) -> HandLandmarks:
    """Hand network outputs ``(1, 63)``, ``(1, 1)``, ``(1, 1)``, ``(1, 63)`` -> image."""
    raw = np.asarray(landmarks, dtype=np.float64).reshape(NUM_LANDMARKS, 3)
    xy = apply_affine(crop_to_image, raw[:, :2] - 0.5)
    w3 = np.asarray(world, dtype=np.float64).reshape(NUM_LANDMARKS, 3)
    right = float(np.asarray(handedness).reshape(-1)[0])
    if flipped:
        w3 = w3 * np.array([-1.0, 1.0, 1.0])  # mirror back: the network saw a mirrored hand
        right = 1.0 - right
    w3 = w3 @ rotation_z(roi.angle).T
    return HandLandmarks(
        xy.astype(np.float32), w3.astype(np.float32), float(np.asarray(flag).reshape(-1)[0]), right
    )


def roi_from_landmarks(xy: np.ndarray) -> Roi:
    """Next frame's hand region from this frame's 21 hand landmarks (image pixels): the box of
    the palm and lower finger joints in the hand's own axes, grown x2 and shifted to the
    fingers."""
    pts = np.asarray(xy, dtype=np.float64)[_ROI_SUBSET]
    wrist = pts[0]
    knuckle = ((pts[4] + pts[8]) / 2 + pts[6]) / 2  # index & ring MCP, then middle MCP
    angle = _up_angle(wrist, knuckle)
    c, s = math.cos(angle), math.sin(angle)
    # Into the hand's axes (undo the rotation), box there, centre back to the image.
    local = pts @ np.array([[c, -s], [s, c]])
    lo, hi = local.min(0), local.max(0)
    mid = (lo + hi) / 2
    centre = np.array([[c, -s], [s, c]]) @ mid
    raw = Roi(float(centre[0]), float(centre[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1]), angle)
    return transform_roi(raw, scale=LANDMARK_ROI_SCALE, shift_y=LANDMARK_ROI_SHIFT)
