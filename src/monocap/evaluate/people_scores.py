"""Per-person 2D scores of a capture of several people, annotation by annotation (pure).

The labels are COCO-WholeBody people (:func:`monocap.evaluate.groundtruth.read_coco_people`),
on any number of frames. On each labelled frame, the annotations and the captured people
(their boxes, :func:`monocap.evaluate.matching.captured_boxes`) are paired one to one by an
optimal assignment on box IoU, pairs under ``min_iou`` left apart: an annotation without a
person is **not captured**. A paired annotation is scored on its body keypoints as
:mod:`monocap.evaluate.score` scores the body (PCK within 0.1 of the longer side of the
annotation's body box; the projections of the points the stage compared with the
detections, ``compared_keypoints``, and detect's keypoints of confidence >= 0.2).
Then the annotations of one labelled person (``label`` of each annotation: which person of
the scene it is) are pooled: captured count, body PCK over their points, median 2D error.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from monocap.evaluate.groundtruth import SLICES, points_box
from monocap.evaluate.matching import captured_boxes, iou
from monocap.evaluate.predictions import Predictions

BODY = SLICES["body"]
PCK_FRACTION = 0.1
DETECT_MIN_CONF = 0.2


@dataclass(frozen=True)
class AnnotationScore:
    """One annotation: its ``frame`` (row of the labels), ``annotation`` id, ``label`` (the
    scene's person it shows), the captured ``person`` (None: not captured) with box ``iou``,
    its ``points`` (labelled body keypoints), how many the stage (``correct``) and detect
    (``detect_correct``) put within the PCK threshold, the stage's 2D ``errors_px`` and
    whether the stage has a result for that person on that frame (``staged``; before fit,
    or a frame fit left the person out, it has none)."""

    frame: int
    annotation: int
    label: int
    person: int | None
    iou: float
    points: int
    correct: int
    detect_correct: int
    errors_px: tuple[float, ...]
    staged: bool = True


@dataclass(frozen=True)
class PersonScore:
    """A labelled person's annotations pooled: ``annotations``, ``captured``, body PCK of
    the stage and of detect over the captured ones' points (NaN without any; the stage's
    NaN too when it has no result on any of them), the median 2D error in pixels, the worst
    annotation's PCK and the captured people (track ids)."""

    label: int
    annotations: int
    captured: int
    pck: float
    detect_pck: float
    median_px: float
    worst_pck: float
    people: tuple[int, ...]


def _pair(boxes: Mapping[int, np.ndarray], ann_boxes: np.ndarray, min_iou: float) -> dict:
    """``{annotation row: (person, iou)}`` of the most total IoU, pairs >= ``min_iou``."""
    ids = sorted(p for p, b in boxes.items() if np.isfinite(b).all())
    if not ids or not len(ann_boxes):
        return {}
    m = np.array([[iou(boxes[p], a) for p in ids] for a in ann_boxes])
    rows, cols = linear_sum_assignment(-m)
    return {
        int(r): (ids[c], float(m[r, c]))
        for r, c in zip(rows, cols, strict=True)
        if m[r, c] >= min_iou
    }


def annotation_scores(
    people: Sequence,
    predictions: Mapping[int, Predictions],
    labels: Mapping[int, int] | None = None,
    min_iou: float = 0.3,
) -> list[AnnotationScore]:
    """Score every annotation of ``people`` (one ``People`` per frame, the rows of the
    predictions) against the captured ``predictions`` ``{person id: Predictions}``;
    ``labels`` ``{annotation id: scene person}`` (an annotation without one is its own)."""
    labels = labels or {}
    boxes = {
        pid: captured_boxes(p.points_2d, p.valid_3d, p.detect_2d, p.detect_conf)
        for pid, p in predictions.items()
    }
    out = []
    for f, ppl in enumerate(people):
        if not len(ppl.ids):
            continue
        pairs = _pair({pid: b[f] for pid, b in boxes.items()}, ppl.boxes, min_iou)
        for row, aid in enumerate(int(a) for a in ppl.ids):
            gt = ppl.points[row, BODY]
            ok = ppl.flags[row, BODY] > 0
            box = points_box(gt, ok)
            thr = PCK_FRACTION * float(max(box[2] - box[0], box[3] - box[1]))
            pid, overlap = pairs.get(row, (None, float("nan")))
            correct = detect_correct = 0
            errors: tuple[float, ...] = ()
            staged = False
            if pid is not None:
                pred = predictions[pid]
                # The points fit compared with the detections: labels mark what people
                # see as the joints, as the detector was taught, not the model's centres.
                dist = np.linalg.norm(pred.compared_or_model_2d[f, BODY] - gt, axis=-1)
                use = ok & pred.valid_3d[f, BODY] & np.isfinite(dist)
                correct = int((dist[use] <= thr).sum())
                errors = tuple(float(d) for d in dist[use])
                staged = bool(pred.has_stage[f])
                ddist = np.linalg.norm(pred.detect_2d[f, BODY] - gt, axis=-1)
                duse = ok & (pred.detect_conf[f, BODY] >= DETECT_MIN_CONF) & np.isfinite(ddist)
                detect_correct = int((ddist[duse] <= thr).sum())
            out.append(
                AnnotationScore(
                    f,
                    aid,
                    int(labels.get(aid, aid)),
                    pid,
                    overlap,
                    int(ok.sum()),
                    correct,
                    detect_correct,
                    errors,
                    staged,
                )
            )
    return out


def person_scores(scores: Sequence[AnnotationScore]) -> list[PersonScore]:
    """The annotations of each labelled person pooled (ascending labels). A keypoint the
    stage leaves out counts as wrong (PCK is over the labelled points), unless the stage has
    no result on any captured annotation of the person (not fitted yet): then its PCK is NaN
    (n/a), not 0."""
    out = []
    for label in sorted({s.label for s in scores}):
        mine = [s for s in scores if s.label == label]
        got = [s for s in mine if s.person is not None]
        pts = sum(s.points for s in got)
        staged = any(s.staged for s in got)
        errs = [e for s in got for e in s.errors_px]
        out.append(
            PersonScore(
                label,
                len(mine),
                len(got),
                sum(s.correct for s in got) / pts if pts and staged else float("nan"),
                sum(s.detect_correct for s in got) / pts if pts else float("nan"),
                float(np.median(errs)) if errs else float("nan"),
                min(
                    (s.correct / s.points for s in got if s.points and staged),
                    default=float("nan"),
                ),
                tuple(sorted({s.person for s in got if s.person is not None})),
            )
        )
    return out
