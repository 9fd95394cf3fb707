"""Identity association between frames (pure): who in this frame is who in the last one.

Tracks (people of the previous frame, and people lost a few frames ago) and candidates
(people found in this frame) are compared by the overlap of their body regions and the
similarity of their body keypoints; an optimal one-to-one assignment
(``scipy.optimize.linear_sum_assignment``) on ``1 - similarity`` pairs them, pairs under
``TrackerSettings.min_similarity`` staying apart. docs/multi.md explains the choices.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from monocap.detect.geometry import Roi, roi_iou


@dataclass(frozen=True)
class TrackerSettings:
    """Options of the several-people tracker; fingerprinted for resume (with max_people)."""

    max_lost: int = 30  # frames a track out of view is remembered (then its id is retired)
    min_similarity: float = 0.25  # weakest pairing of a track and a person that is accepted
    # A detection whose region's centre is this close to a tracked region's (a fraction of
    # the smaller region's side) is that person (detect.multi.same_place).
    covered_distance: float = 0.25
    duplicate_iou: float = 0.6  # two people whose keypoint boxes overlap this much are one
    duplicate_oks: float = 0.5  # ... or whose confident keypoints are this similar
    oks_sigma: float = 0.1  # keypoint distance scale, a fraction of the person's box size
    # The person detector also runs on square tiles of the frame (detect.multi.tile_squares):
    # people far away, a few pixels in the whole frame's 224-px view, are found.
    tiles: bool = True
    # Each crop is searched with the other people found painted over (monocap.track.mask):
    # given a crop of two overlapping people the landmark network returns either or a mix.
    mask_others: bool = True
    # ... and a person lost this many frames ago or fewer is looked for where they were,
    # with the people found painted over, while someone stands there (hidden behind them).
    search_lost: int = 10
    # A new person (no track continues in it) with this many confident keypoints each
    # within part_distance of its size from the same keypoint of someone found is a part
    # of that one (their legs, found again by a crop; detect.multi), not a person: 0 keeps
    # every new person.
    part_points: int = 4
    part_distance: float = 0.1

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Body:
    """A person as association sees it: ``roi`` the body region, ``xy (K, 2)`` body
    keypoints in image pixels and ``conf (K,)`` their confidences (0: missing)."""

    roi: Roi | None
    xy: np.ndarray
    conf: np.ndarray

    def box(self) -> np.ndarray | None:
        """``(4,)`` x0, y0, x1, y1 pixels of the confident keypoints, None without any."""
        ok = (self.conf > 0) & np.isfinite(self.xy).all(axis=1)
        if not ok.any():
            return None
        pts = self.xy[ok].astype(np.float64)
        return np.concatenate([pts.min(axis=0), pts.max(axis=0)])


def box_iou(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """IoU of two axis-aligned boxes ``(4,)`` (0 when either is None or degenerate)."""
    if a is None or b is None:
        return 0.0
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def keypoint_similarity(a: Body, b: Body, sigma: float) -> float:
    """COCO-style object keypoint similarity in [0, 1]: mean over the keypoints confident in
    both of ``exp(-d^2 / (2 (sigma s)^2))``, ``s`` the diagonal of ``a``'s keypoint box
    (pixels); 0 when they share no keypoint."""
    both = (a.conf > 0) & (b.conf > 0)
    both &= np.isfinite(a.xy).all(axis=1) & np.isfinite(b.xy).all(axis=1)
    box = a.box()
    if not both.any() or box is None:
        return 0.0
    s = max(float(np.hypot(box[2] - box[0], box[3] - box[1])), 1.0)
    d2 = ((a.xy[both] - b.xy[both]).astype(np.float64) ** 2).sum(axis=1)
    return float(np.exp(-d2 / (2 * (sigma * s) ** 2)).mean())


def similarity(track: Body, cand: Body, s: TrackerSettings) -> float:
    """Half region overlap (rotated ROIs), half keypoint similarity: in [0, 1]."""
    overlap = roi_iou(track.roi, cand.roi) if track.roi and cand.roi else 0.0
    return 0.5 * overlap + 0.5 * keypoint_similarity(track, cand, s.oks_sigma)


def associate(tracks: list[Body], cands: list[Body], s: TrackerSettings) -> dict[int, int]:
    """``{candidate index: track index}``: the optimal assignment on ``1 - similarity``,
    keeping pairs of similarity >= ``s.min_similarity``. Deterministic (ties go to the
    lower indices, as linear_sum_assignment resolves them)."""
    if not tracks or not cands:
        return {}
    sim = np.array([[similarity(t, c, s) for t in tracks] for c in cands])
    rows, cols = linear_sum_assignment(1.0 - sim)
    return {
        int(r): int(c) for r, c in zip(rows, cols, strict=True) if sim[r, c] >= s.min_similarity
    }


def confident_similarity(a: Body, b: Body, sigma: float, min_conf: float = 0.5) -> float:
    """:func:`keypoint_similarity` over the keypoints of confidence >= ``min_conf`` in both
    (at least 4; else 0): the points the landmark network is sure of. Two crops of one
    person agree on those even where they guess the unseen ones (an upper-body shot's legs)
    differently."""
    keep = (a.conf >= min_conf) & (b.conf >= min_conf)
    if keep.sum() < 4:
        return 0.0
    return keypoint_similarity(
        Body(a.roi, a.xy, np.where(keep, a.conf, 0.0)),
        Body(b.roi, b.xy, np.where(keep, b.conf, 0.0)),
        sigma,
    )


def duplicates(bodies: list[Body], s: TrackerSettings) -> list[int]:
    """Indices of ``bodies`` to keep when several crops landed on one person: in order,
    each body is dropped when its keypoint box overlaps a kept one's by
    ``s.duplicate_iou`` or more, or their confident keypoints coincide
    (:func:`confident_similarity` >= ``s.duplicate_oks``); so list the preferred ones first."""
    kept: list[int] = []
    for i, b in enumerate(bodies):
        if all(
            box_iou(b.box(), bodies[j].box()) < s.duplicate_iou
            and confident_similarity(b, bodies[j], s.oks_sigma) < s.duplicate_oks
            for j in kept
        ):
            kept.append(i)
    return kept


def part_of(a: Body, b: Body, s: TrackerSettings, min_conf: float = 0.5) -> bool:
    """Whether ``a`` is a part of ``b`` found again: at least ``s.part_points`` keypoints
    confident (>= ``min_conf``) in both lie within ``s.part_distance`` of ``b``'s keypoint
    box diagonal from each other. Two people side by side or one behind the other share no
    such points; a crop of someone's legs returns their hips, knees and ankles where the
    whole person's are, and guesses the rest."""
    box = b.box()
    if s.part_points <= 0 or box is None:
        return False
    both = (a.conf >= min_conf) & (b.conf >= min_conf)
    both &= np.isfinite(a.xy).all(axis=1) & np.isfinite(b.xy).all(axis=1)
    size = max(float(np.hypot(box[2] - box[0], box[3] - box[1])), 1.0)
    d = np.linalg.norm((a.xy[both] - b.xy[both]).astype(np.float64), axis=1)
    return int((d <= s.part_distance * size).sum()) >= s.part_points
