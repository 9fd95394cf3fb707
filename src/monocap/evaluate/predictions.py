"""What a work directory predicts for the ground truth's frames, in the standard layout.

Reads ``WORK/<stage>/NNNNNN.npz`` (fit or refine: ``keypoints`` stacked by
``keypoint_groups`` / ``keypoint_starts``, and the ``camera`` they were fitted with) and
``WORK/detect/NNNNNN.npz`` (the 2D keypoints and their confidences, docs/detect.md).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monocap.detect.people import persons
from monocap.errors import StageInputMissing
from monocap.evaluate.groundtruth import K_STANDARD, SLICES, standard_from_groups
from monocap.io.workdir import Freshness, WorkDir
from monocap.skeleton import KEYPOINT_GROUPS
from monocap.track.records import fit_person
from monocap.track.visibility import multi_fields

log = logging.getLogger(__name__)

STAGE_FIELDS = ("keypoints", "compared_keypoints", "keypoint_groups", "keypoint_starts", "camera")
# Detect record field prefix -> keypoint group (the feet are stacked in feet_xy, left first).
DETECT_GROUPS = {g.record_prefix: g.value for g in KEYPOINT_GROUPS if not g.is_foot}
DETECT_FIELDS = tuple(f"{p}_{s}" for p in DETECT_GROUPS for s in ("xy", "conf")) + (
    "feet_xy",
    "feet_conf",
    "presence",
)


@dataclass(frozen=True)
class Predictions:
    """Per ground-truth frame (axis F): the stage's ``points_3d (F, K, 3)`` metres and their
    projections ``points_2d (F, K, 2)`` pixels, ``valid_3d (F, K)``; ``has_stage (F,)``;
    detect's ``detect_2d (F, K, 2)`` pixels, ``detect_conf (F, K)``, ``has_detect (F,)``
    and ``presence (F,)``. NaN / False where a file or a keypoint is missing.
    ``compared_3d (F, K, 3)`` / ``compared_2d (F, K, 2)``: the points the stage's 2D terms
    compared with the detections (the record's ``compared_keypoints``: the detector's own
    definitions of the body and feet) and their projections; the model's where a record
    has none."""

    stage: str
    points_3d: np.ndarray
    points_2d: np.ndarray
    valid_3d: np.ndarray
    has_stage: np.ndarray
    detect_2d: np.ndarray
    detect_conf: np.ndarray
    has_detect: np.ndarray
    presence: np.ndarray
    compared_3d: np.ndarray | None = None
    compared_2d: np.ndarray | None = None

    @property
    def compared_or_model_2d(self) -> np.ndarray:
        return self.points_2d if self.compared_2d is None else self.compared_2d

    def as_compared(self) -> Predictions:
        """These predictions with the compared points as the points scored (a truth in
        the detector's definitions)."""
        if self.compared_3d is None or self.compared_2d is None:
            return self
        ok = self.valid_3d & np.isfinite(self.compared_3d).all(axis=-1)
        return dataclasses.replace(
            self, points_3d=self.compared_3d, points_2d=self.compared_2d, valid_3d=ok
        )


def project(points: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Pinhole projection ``(..., 3)`` metres -> ``(..., 2)`` pixels; camera (fx, fy, cx, cy)."""
    fx, fy, cx, cy = (float(v) for v in camera)
    z = np.where(np.abs(points[..., 2]) > 1e-9, points[..., 2], np.nan)
    return np.stack([fx * points[..., 0] / z + cx, fy * points[..., 1] / z + cy], axis=-1)


def detect_to_standard(rec: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A detect record's 2D keypoints ``(K, 2)`` and confidences ``(K,)``, standard layout."""
    xy = np.full((K_STANDARD, 2), np.nan)
    conf = np.zeros(K_STANDARD)
    for prefix, group in DETECT_GROUPS.items():
        if f"{prefix}_xy" in rec:
            sl = SLICES[group]
            xy[sl] = rec[f"{prefix}_xy"]
            conf[sl] = rec[f"{prefix}_conf"]
    if "feet_xy" in rec:
        for side, group in enumerate(("L_foot", "R_foot")):
            sl = SLICES[group]
            xy[sl] = rec["feet_xy"][side]
            conf[sl] = rec["feet_conf"][side]
    conf = np.where(np.isfinite(xy).all(axis=1), np.nan_to_num(conf), 0.0)
    return xy, conf


def _person_of(rec: dict[str, np.ndarray] | None, person: int | None, fit: bool):
    """Track ``person``'s one-person record of a stage (``fit``) or detect record of several
    people; the record itself for None or a one-person record (person 0)."""
    if rec is None or person is None:
        return rec
    if fit:
        return fit_person(rec, person)
    if "person_ids" not in rec:
        return rec if person == 0 else None
    return next((p for pid, p in persons(rec) if pid == person), None)


def load_predictions(
    work_dir: Path, stage: str, frames: np.ndarray, person: int | None = None
) -> Predictions:
    """Read ``stage`` and detect results of ``frames (F,)`` from the work directory: of the
    flat person, or of track ``person`` in records of several people (docs/multi.md)."""
    work = WorkDir(work_dir)
    if not work.stage_dir(stage).is_dir() and not work.stage_dir("detect").is_dir():
        raise StageInputMissing(
            f"{work_dir} has neither {stage}/ nor detect/ results; run "
            f"`monocap detect` and `monocap {stage}` first"
        )
    n = len(frames)
    p3 = np.full((n, K_STANDARD, 3), np.nan)
    p2 = np.full((n, K_STANDARD, 2), np.nan)
    c3 = np.full((n, K_STANDARD, 3), np.nan)
    c2 = np.full((n, K_STANDARD, 2), np.nan)
    v3 = np.zeros((n, K_STANDARD), bool)
    has_stage = np.zeros(n, bool)
    d2 = np.full((n, K_STANDARD, 2), np.nan)
    dc = np.zeros((n, K_STANDARD))
    has_det = np.zeros(n, bool)
    presence = np.zeros(n)
    fresh = Freshness(work)
    for i, f in enumerate(frames):
        # A stage's record is scored only while it is current (io.workdir.Freshness).
        fields = STAGE_FIELDS if person is None else None
        rec = _person_of(work.read_current(stage, int(f), fields, fresh), person, fit=True)
        if rec is not None and "keypoints" in rec:
            groups = [str(g) for g in rec["keypoint_groups"]]
            pts, have = standard_from_groups(rec["keypoints"], groups, rec["keypoint_starts"])
            p3[i], v3[i] = pts, have & np.isfinite(pts).all(axis=1)
            p2[i] = project(pts, rec["camera"])
            c3[i], c2[i] = pts, p2[i]
            if "compared_keypoints" in rec:
                c3[i] = standard_from_groups(
                    rec["compared_keypoints"], groups, rec["keypoint_starts"]
                )[0]
                c2[i] = project(c3[i], rec["camera"])
            has_stage[i] = True
        fields = DETECT_FIELDS if person is None else multi_fields(DETECT_FIELDS)
        det = _person_of(work.read_current("detect", int(f), fields, fresh), person, fit=False)
        if det is not None:
            d2[i], dc[i] = detect_to_standard(det)
            has_det[i] = True
            presence[i] = float(det.get("presence", 0.0))
    if not has_stage.any():
        log.warning("no %s results for the ground truth's frames in %s", stage, work_dir)
    return Predictions(stage, p3, p2, v3, has_stage, d2, dc, has_det, presence, c3, c2)
