"""ID switches and fragmentation of tracks against hand-labelled identities (pure).

Labels (``tests/data/identity/*.json``, docs/multi.md): on some frames, one box per
labelled person, ``[frame, person, x0, y0, x1, y1]`` in image pixels. Tracks: per frame,
``{track id: box (4,) x0, y0, x1, y1}``. On every labelled frame the labelled people and
the tracks are matched one to one by box overlap (an optimal assignment on IoU, pairs
under ``min_iou`` left unmatched). Then, over the labelled frames in order:

* an **ID switch** of a person: matched to another track than at its previous match
  (CLEAR-MOT's IDSW);
* a **fragmentation** of a person: matched again after labelled frames where it was not
  (its track was interrupted);
* a **track jump**: a track matched to another person than at its previous match (the
  single-person tracker's failure: following one person, then another).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from monocap.errors import BadGroundTruth

LABELS_KIND = "monocap-identity-labels"


@dataclass(frozen=True)
class Labels:
    """Hand labels of one video: ``boxes[frame][person] = (4,) float64 pixels``."""

    source: str
    main: tuple[int, ...]
    boxes: dict[int, dict[int, np.ndarray]]


def load_labels(path: Path) -> Labels:
    """Read a labels file (BadGroundTruth when it is not one)."""
    try:
        doc = json.loads(Path(path).read_text())
        if doc.get("kind") != LABELS_KIND:
            raise BadGroundTruth(f"{path}: not a {LABELS_KIND} file")
        boxes: dict[int, dict[int, np.ndarray]] = {}
        for row in doc["labels"]:
            frame, person, *box = row
            b = np.asarray(box, np.float64)
            if b.shape != (4,) or not (b[2] > b[0] and b[3] > b[1]):
                raise BadGroundTruth(f"{path}: bad box {row}")
            boxes.setdefault(int(frame), {})[int(person)] = b
        return Labels(str(doc["source"]), tuple(int(p) for p in doc["main"]), boxes)
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise BadGroundTruth(f"cannot read identity labels {path}: {err}") from err


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two axis-aligned boxes ``(4,)`` x0, y0, x1, y1."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return float(inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter))


def match_frame(
    labelled: dict[int, np.ndarray], tracks: dict[int, np.ndarray], min_iou: float
) -> dict[int, int]:
    """``{person: track}`` of one frame: the assignment of most total IoU, pairs >= min_iou."""
    people, ids = sorted(labelled), sorted(tracks)
    if not people or not ids:
        return {}
    iou = np.array([[box_iou(labelled[p], tracks[t]) for t in ids] for p in people])
    rows, cols = linear_sum_assignment(-iou)
    return {people[r]: ids[c] for r, c in zip(rows, cols, strict=True) if iou[r, c] >= min_iou}


@dataclass
class PersonScore:
    """One labelled person: labelled frames, matched frames, ID switches, fragmentations
    and the tracks it was matched to (in order of first match)."""

    labelled: int = 0
    matched: int = 0
    switches: int = 0
    fragments: int = 0
    tracks: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class IdentityScore:
    """Per labelled person scores, and track jumps per track."""

    people: dict[int, PersonScore]
    jumps: dict[int, int]


def score(labels: Labels, tracks: dict[int, dict[int, np.ndarray]], min_iou: float = 0.3):
    """Score ``tracks[frame][track id] = box`` against ``labels`` (frames without a track
    entry have no tracks). Returns an :class:`IdentityScore`."""
    people: dict[int, PersonScore] = {}
    last_track: dict[int, int] = {}
    gap: dict[int, bool] = {}
    last_person: dict[int, int] = {}
    jumps: dict[int, int] = {}
    for frame in sorted(labels.boxes):
        labelled = labels.boxes[frame]
        matches = match_frame(labelled, tracks.get(frame, {}), min_iou)
        for p in labelled:
            s = people.setdefault(p, PersonScore())
            s.labelled += 1
            t = matches.get(p)
            if t is None:
                gap[p] = p in last_track
                continue
            s.matched += 1
            if p in last_track and last_track[p] != t:
                s.switches += 1
            if gap.get(p):
                s.fragments += 1
            gap[p] = False
            last_track[p] = t
            if t not in s.tracks:
                s.tracks.append(t)
        for p, t in matches.items():
            if t in last_person and last_person[t] != p:
                jumps[t] = jumps.get(t, 0) + 1
            jumps.setdefault(t, 0)
            last_person[t] = p
    return IdentityScore(people, jumps)


@dataclass(frozen=True)
class UnlabelledTrack:
    """A track that is no labelled person: its id, ``frames`` seen and first frame."""

    track: int
    frames: int
    first: int


def unlabelled_tracks(
    labels: Labels,
    tracks: dict[int, dict[int, np.ndarray]],
    min_iou: float = 0.3,
    near: int | None = None,
) -> list[UnlabelledTrack]:
    """The tracks (of every frame of ``tracks``, not only the labelled ones) that are never
    a labelled person: on none of their frames matched (:func:`match_frame`, one to one) to
    a labelled person's box of the nearest labelled frame (either, where two are as near),
    no farther than ``near`` frames (default: half the median spacing of the labelled
    frames, so each frame has its labelled neighbour). False tracks: a crop of something
    that is no person, a second track on a part of someone tracked already (it loses the
    match to that person's own track), or a person left unlabelled. A track seen only on
    frames farther than ``near`` from any labelled frame cannot be told and is not listed.
    Ascending track ids."""
    labelled = np.array(sorted(labels.boxes))
    if not len(labelled):
        return []
    if near is None:
        gaps = np.diff(labelled)
        near = int(np.median(gaps)) // 2 if len(gaps) else 0
    seen: dict[int, list[int]] = {}
    person: set[int] = set()
    checked: set[int] = set()
    for frame in sorted(tracks):
        here = tracks[frame]
        d = np.abs(labelled - frame)
        nearest = [int(lf) for lf in labelled[d == d.min()]] if d.min() <= near else []
        for t in here:
            seen.setdefault(t, []).append(frame)
            if nearest:
                checked.add(t)
        for lf in nearest:
            person.update(match_frame(labels.boxes[lf], here, min_iou).values())
    return [
        UnlabelledTrack(t, len(f), min(f))
        for t, f in sorted(seen.items())
        if t in checked and t not in person
    ]
