"""Which annotated person is the one monocap captured: box overlap (pure functions).

A photo with several people has several COCO-WholeBody annotations; monocap captures one
person. The captured person's box (the stage's projected keypoints, else detect's)
is compared with each annotation's box (its ``bbox`` when given, else the box of its
labelled points) and the annotation of largest intersection over union is scored.
Boxes are ``(4,)`` pixels: x0, y0, x1, y1.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

# People and points_box live with the annotations they describe (groundtruth reads them).
from monocap.evaluate.groundtruth import GroundTruth, People, points_box

__all__ = ["Match", "People", "captured_boxes", "iou", "match_people", "points_box"]

MIN_CONF = 0.2


@dataclass(frozen=True)
class Match:
    """The annotation kept for a frame: its ``annotation_id`` (None: no one annotated),
    its ``iou`` with the captured person's box (NaN: nobody was captured, and the
    annotation with the most labelled points was kept), and how many ``people`` the image has."""

    frame: int
    annotation_id: int | None
    iou: float
    people: int


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boxes ``(4,)``; 0 when either is missing or empty."""
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return 0.0
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(w, 0.0) * max(h, 0.0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def captured_boxes(
    stage_2d: np.ndarray, stage_valid: np.ndarray, detect_2d: np.ndarray, detect_conf: np.ndarray
) -> np.ndarray:
    """The captured person's box per frame ``(F, 4)``: of the stage's projected keypoints
    ``(F, K, 2)`` (every group, as a COCO box covers the whole person) where valid, else of
    detect's of confidence >= 0.2."""
    out = np.full((len(stage_2d), 4), np.nan)
    for f in range(len(stage_2d)):
        box = points_box(stage_2d[f], stage_valid[f])
        if not np.isfinite(box).all():
            box = points_box(detect_2d[f], detect_conf[f] >= MIN_CONF)
        out[f] = box
    return out


def match_people(
    gt: GroundTruth, people: list[People], boxes: np.ndarray
) -> tuple[GroundTruth, list[Match]]:
    """``gt`` with each frame's 2D truth replaced by the annotation whose box overlaps the
    captured box ``boxes (F, 4)`` most; frames without a captured box keep ``gt``'s choice
    (the most labelled points). Returns the new ground truth and one :class:`Match` per frame."""
    p2 = gt.points_2d.copy()
    valid = gt.valid_2d.copy()
    visible = None if gt.visible is None else gt.visible.copy()
    matches = []
    for f, ppl in enumerate(people):
        if len(ppl.ids) == 0:
            matches.append(Match(int(gt.frames[f]), None, float("nan"), 0))
            continue
        scores = [iou(boxes[f], b) for b in ppl.boxes]
        if np.isfinite(boxes[f]).all():
            best = int(np.argmax(scores))
            p2[f], valid[f] = ppl.points[best], ppl.flags[best] > 0
            if visible is not None:
                visible[f] = ppl.flags[best] >= 2
            matches.append(Match(int(gt.frames[f]), int(ppl.ids[best]), scores[best], len(ppl.ids)))
        else:
            most = int(np.argmax((ppl.flags > 0).sum(axis=1)))
            matches.append(Match(int(gt.frames[f]), int(ppl.ids[most]), float("nan"), len(ppl.ids)))
    out = dataclasses.replace(gt, points_2d=p2, valid_2d=valid, visible=visible)
    return out, matches
