"""The per-frame detect result as dataclasses, and its flat npz record (docs/detect.md).

Every field is always written, so a frame with no person or a missing hand has the same
fields as any other: presence 0, NaN coordinates, confidence 0, zero maps, NaN regions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monocap import skeleton
from monocap.detect.geometry import Roi
from monocap.detect.measure import MAP_SIZE

K_BODY = len(skeleton.BODY_KEYPOINTS)
P_BODY = len(skeleton.BODY_PARTS)
K_HAND = len(skeleton.HAND_KEYPOINTS)
P_HAND = len(skeleton.HAND_PARTS)
K_FACE = len(skeleton.FACE_KEYPOINTS)
MAP_DTYPE = np.float16
# S values below this are stored as exact zeros: the networks' near-zero tails would otherwise
# fill every float16 map with noise that compresses poorly and means nothing.
S_FLOOR = 1e-3

# How the body region of a frame was found.
SOURCE_NONE, SOURCE_DETECTOR, SOURCE_TRACKED = 0, 1, 2


def _nan(*shape: int) -> np.ndarray:
    return np.full(shape, np.nan, np.float32)


def roi_array(roi: Roi | None) -> np.ndarray:
    return _nan(5) if roi is None else roi.as_array()


def roi_or_none(a: np.ndarray | None) -> Roi | None:
    """Inverse of the NaN-for-missing ROI encoding of a record field."""
    if a is None:
        return None
    a = np.asarray(a, np.float64).reshape(-1)
    if a.size != 5 or not np.isfinite(a).all() or a[2] <= 0:
        return None
    return Roi.from_array(a)


@dataclass(frozen=True)
class PartResult:
    """A body or a hand: keypoints, orientations, maps and where they came from.

    xy ``(K, 2)`` image pixels; conf ``(K,)``; direction ``(P, 3)`` unit, camera coords;
    dir_conf ``(P,)``; S ``(K, 46, 46)``, L ``(3P, 46, 46)``; map_to_image ``(2, 3)``;
    roi: the crop the network saw; presence: the network's score (0 when not run);
    next_roi: the region to track from in the next frame (None to re-find it).
    """

    xy: np.ndarray
    conf: np.ndarray
    direction: np.ndarray
    dir_conf: np.ndarray
    S: np.ndarray
    L: np.ndarray
    map_to_image: np.ndarray
    roi: Roi | None
    presence: float
    next_roi: Roi | None

    @staticmethod
    def missing(k: int, p: int, presence: float = 0.0) -> PartResult:
        return PartResult(
            xy=_nan(k, 2),
            conf=np.zeros(k, np.float32),
            direction=np.zeros((p, 3), np.float32),
            dir_conf=np.zeros(p, np.float32),
            S=np.zeros((k, MAP_SIZE, MAP_SIZE), np.float32),
            L=np.zeros((3 * p, MAP_SIZE, MAP_SIZE), np.float32),
            map_to_image=_nan(2, 3),
            roi=None,
            presence=presence,
            next_roi=None,
        )

    def fields(self, prefix: str) -> dict[str, np.ndarray]:
        return {
            f"{prefix}_xy": self.xy.astype(np.float32),
            f"{prefix}_conf": self.conf.astype(np.float32),
            f"{prefix}_dir": self.direction.astype(np.float32),
            f"{prefix}_dir_conf": self.dir_conf.astype(np.float32),
            f"{prefix}_S": np.where(self.S < S_FLOOR, 0.0, self.S).astype(MAP_DTYPE),
            f"{prefix}_L": self.L.astype(MAP_DTYPE),
            f"{prefix}_map_to_image": self.map_to_image.astype(np.float32),
            f"{prefix}_roi": roi_array(self.roi),
            f"{prefix}_presence": np.float32(self.presence),
            f"track_{prefix}_roi": roi_array(self.next_roi),
        }


@dataclass(frozen=True)
class FaceResult:
    """Face: ``xy (30, 2)`` skeleton.FACE_KEYPOINTS, ``conf (30,)``, the full ``mesh
    (468, 2)`` image pixels, the crop ``roi``, ``presence`` and ``next_roi``."""

    xy: np.ndarray
    conf: np.ndarray
    mesh: np.ndarray
    roi: Roi | None
    presence: float
    next_roi: Roi | None

    @staticmethod
    def missing(presence: float = 0.0) -> FaceResult:
        return FaceResult(
            _nan(K_FACE, 2), np.zeros(K_FACE, np.float32), _nan(468, 2), None, presence, None
        )

    def fields(self) -> dict[str, np.ndarray]:
        return {
            "face_xy": self.xy.astype(np.float32),
            "face_conf": self.conf.astype(np.float32),
            "face_mesh": self.mesh.astype(np.float32),
            "face_roi": roi_array(self.roi),
            "face_presence": np.float32(self.presence),
            "track_face_roi": roi_array(self.next_roi),
        }


@dataclass(frozen=True)
class FrameDetection:
    """Everything detect found in one frame (see docs/detect.md for the record fields)."""

    presence: float
    source: int
    people: int
    body: PartResult
    L_hand: PartResult
    R_hand: PartResult
    face: FaceResult
    feet_xy: np.ndarray  # (2, 3, 2) left/right x big toe, small toe, heel; NaN if missing
    feet_conf: np.ndarray  # (2, 3)
    body_landmarks: np.ndarray  # (33, 2) BlazePose landmarks, image pixels (NaN: none)
    body_landmarks_conf: np.ndarray  # (33,)
    body_world: np.ndarray  # (33, 3) metres, camera axes, origin mid-hip (NaN: none)
    track_age: int  # frames since the detector last placed the body region

    @staticmethod
    def empty(people: int = 0, track_age: int = 0) -> FrameDetection:
        return FrameDetection(
            presence=0.0,
            source=SOURCE_NONE,
            people=people,
            body=PartResult.missing(K_BODY, P_BODY),
            L_hand=PartResult.missing(K_HAND, P_HAND),
            R_hand=PartResult.missing(K_HAND, P_HAND),
            face=FaceResult.missing(),
            feet_xy=_nan(2, 3, 2),
            feet_conf=np.zeros((2, 3), np.float32),
            body_landmarks=_nan(33, 2),
            body_landmarks_conf=np.zeros(33, np.float32),
            body_world=_nan(33, 3),
            track_age=track_age,
        )

    def to_record(self) -> dict[str, np.ndarray]:
        """The flat dict of arrays written to ``WORK/detect/NNNNNN.npz``."""
        rec: dict[str, np.ndarray] = {
            "presence": np.float32(self.presence),
            "body_source": np.int8(self.source),
            "people": np.int16(self.people),
            "track_age": np.int32(self.track_age),
            "feet_xy": self.feet_xy.astype(np.float32),
            "feet_conf": self.feet_conf.astype(np.float32),
            "body_landmarks": self.body_landmarks.astype(np.float32),
            "body_landmarks_conf": self.body_landmarks_conf.astype(np.float32),
            "body_world": self.body_world.astype(np.float32),
        }
        rec.update(self.body.fields(skeleton.Group.body.record_prefix))
        rec.update(self.L_hand.fields(skeleton.Group.L_hand.record_prefix))
        rec.update(self.R_hand.fields(skeleton.Group.R_hand.record_prefix))
        rec.update(self.face.fields())
        return rec
