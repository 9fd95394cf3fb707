"""monocap.evaluate.people_scores: annotations paired one to one with captured people by box
overlap, scored on the body, pooled per labelled person."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from monocap.evaluate.groundtruth import K_STANDARD, SLICES, People
from monocap.evaluate.people_scores import annotation_scores, person_scores
from monocap.evaluate.predictions import Predictions

BODY = SLICES["body"]


def _body(x0: float, y0: float) -> np.ndarray:
    """A 100 x 300 px body of 18 keypoints at (x0, y0), the rest of the layout NaN."""
    pts = np.full((K_STANDARD, 2), np.nan)
    n = BODY.stop - BODY.start
    pts[BODY, 0] = x0 + np.linspace(0, 100, n)
    pts[BODY, 1] = y0 + np.linspace(0, 300, n)
    return pts


def _pred(points: list[np.ndarray]) -> Predictions:
    p2 = np.stack(points)
    valid = np.isfinite(p2).all(axis=-1)
    n = len(points)
    return Predictions(
        "fit",
        np.zeros((n, K_STANDARD, 3)),
        p2,
        valid,
        np.ones(n, bool),
        p2,
        valid * 1.0,
        np.ones(n, bool),
        np.ones(n),
    )


def _people(rows: list[list[tuple[int, np.ndarray]]]) -> list[People]:
    out = []
    for anns in rows:
        pts = np.stack([p for _, p in anns])
        flags = np.where(np.isfinite(pts).all(axis=-1), 2.0, 0.0)
        boxes = np.array([[*np.nanmin(p, axis=0), *np.nanmax(p, axis=0)] for p in pts])
        out.append(People(np.array([a for a, _ in anns]), pts, flags, boxes))
    return out


def test_pairs_are_one_to_one_and_pooled_per_label() -> None:
    a, b = _body(0, 0), _body(60, 0)  # two people overlapping by 40 %
    # Track 7 follows person A exactly; track 9 sits 20 px right of B on frame 0 (PCK
    # threshold 30 px: all correct) and 40 px right on frame 1 (all wrong).
    preds = {
        7: _pred([a, a]),
        9: _pred([b + [20, 0], b + [40, 0]]),
    }
    people = _people([[(1, a), (2, b)], [(3, a), (4, b)]])
    scores = annotation_scores(people, preds, {1: 1, 2: 2, 3: 1, 4: 2}, min_iou=0.3)
    assert [(s.annotation, s.label, s.person) for s in scores] == [
        (1, 1, 7),
        (2, 2, 9),
        (3, 1, 7),
        (4, 2, 9),
    ]
    pooled = {p.label: p for p in person_scores(scores)}
    assert pooled[1].pck == 1.0 and pooled[1].captured == 2 and pooled[1].people == (7,)
    assert pooled[2].pck == 0.5 and pooled[2].worst_pck == 0.0
    assert pooled[2].median_px == pytest.approx(30.0)


def test_an_annotation_without_an_overlapping_person_is_not_captured() -> None:
    a = _body(0, 0)
    preds = {3: _pred([_body(500, 0)])}
    scores = annotation_scores(_people([[(1, a)]]), preds, None, min_iou=0.3)
    assert scores[0].person is None and scores[0].label == 1
    (p,) = person_scores(scores)
    assert p.captured == 0 and np.isnan(p.pck)


def test_a_person_the_stage_has_no_result_for_scores_na_not_zero() -> None:
    a = _body(0, 0)
    pred = _pred([a])
    # Before fit: detections only, no stage keypoints.
    pred = replace(
        pred,
        points_2d=np.full_like(pred.points_2d, np.nan),
        valid_3d=np.zeros_like(pred.valid_3d),
        has_stage=np.zeros_like(pred.has_stage),
    )
    (s,) = annotation_scores(_people([[(1, a)]]), {3: pred}, None, min_iou=0.3)
    assert s.person == 3 and not s.staged
    (p,) = person_scores([s])
    assert np.isnan(p.pck) and np.isnan(p.worst_pck) and p.detect_pck == 1.0
    # Fitted with every point wrong: 0, not n/a.
    (s,) = annotation_scores(_people([[(1, a)]]), {3: _pred([a + [0, 200]])}, None, 0.0)
    (p,) = person_scores([s])
    assert p.pck == 0.0
