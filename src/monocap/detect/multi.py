"""Several people per frame (``--max-people N`` != 1): find everyone, keep their identities.

Each frame (docs/multi.md):

1. every person of the previous record is searched again in the region its landmarks
   left (``track_body_roi``), as the one-person tracker does, with the other people
   painted over (:mod:`monocap.track.mask`); a crop that still found someone else, and
   the region of a person lost a moment ago, is searched once more with everyone found
   painted over (the person behind);
2. the person detector runs on the whole frame and on square tiles of it
   (:func:`detect_everyone`), and each detection whose region is not centred on one of
   those tracked people's regions (:func:`same_place`, ``covered_distance``) is searched
   too (someone who entered, or a tracked person who was lost);
3. of crops that landed on the same person (keypoint boxes overlapping by
   ``duplicate_iou``) the tracked one is kept;
4. the people found are paired with the previous frame's people and with those lost in the
   last ``max_lost`` frames by an optimal assignment on region overlap and keypoint
   similarity (:mod:`monocap.track.assign`); the unpaired get new ids;
5. at most ``max_people`` are kept (0: all), continuing tracks first (by id), then the new
   ones in the detector's order.

Everything the next frame needs is in the record (:mod:`monocap.detect.people`), so the
result depends only on the frame and the previous record: resumable like the one-person
tracker. The hands, face and feet of each person are then measured by
:func:`monocap.detect.tracker.detect_parts`, from that person's own previous regions.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from monocap.detect import blazepose as bp
from monocap.detect import measure as ms
from monocap.detect import tracker as tr
from monocap.detect.geometry import Roi
from monocap.detect.networks import DefaultNetworks
from monocap.detect.people import Lost, is_multi, persons
from monocap.detect.record import SOURCE_DETECTOR, SOURCE_TRACKED, roi_or_none
from monocap.track.assign import (
    Body,
    TrackerSettings,
    associate,
    duplicates,
    part_of,
    similarity,
)
from monocap.track.mask import mask_others
from monocap.track.visibility import keypoint_box

log = logging.getLogger(__name__)

# Two body regions of sides differing by more than this ratio are two people (same_place).
SAME_SIZE = 0.6
# A person found by a masked re-search whose keypoint box lies this much within the box of
# someone found, and is under REMNANT of that one's size, is what the mask left of them
# (a pair of legs), not a person behind (detect.multi._remnant).
INSIDE = 0.7
REMNANT = 0.5


@dataclass(frozen=True)
class _Candidate:
    """A person the pose network confirmed in crop ``roi`` (found by ``source``)."""

    pose: bp.PoseLandmarks
    roi: Roi
    source: int
    body: Body


@dataclass(frozen=True)
class PersonFound:
    """One person of this frame: its track id, where its body is, and the previous
    frame's regions of its hands and face (empty for a new or re-found person)."""

    pid: int
    found: tr.BodyFound
    state: tr.TrackState


@dataclass(frozen=True)
class PeopleFound:
    """This frame's people (ascending ids), the tracks out of view, the next free id and
    how many people the detector saw."""

    people: list[PersonFound]
    lost: Lost
    next_id: int
    detected: int


def _candidate(
    nets: DefaultNetworks, image: np.ndarray, roi: Roi, source: int, s: tr.DetectSettings
) -> _Candidate | None:
    pl = tr._pose(nets, image, roi)
    if pl.score < s.min_body:
        return None
    xy, conf = ms.body_keypoints(pl.xy[:33], pl.visibility[:33])
    return _Candidate(pl, roi, source, Body(bp.roi_from_landmarks(pl.xy), xy, conf))


def _near(roi: Roi, person: dict[str, np.ndarray]) -> bool:
    """Whether the person's keypoint box meets the square around ``roi`` (any rotation)."""
    box = keypoint_box(person)
    if box is None:
        return False
    half = 0.5 * float(np.hypot(roi.width, roi.height))
    return bool(
        box[0] < roi.cx + half
        and box[2] > roi.cx - half
        and box[1] < roi.cy + half
        and box[3] > roi.cy - half
    )


def _search_image(
    image: np.ndarray,
    roi: Roi,
    others: list[dict[str, np.ndarray]],
    own: dict[str, np.ndarray] | None,
    t: TrackerSettings,
) -> np.ndarray:
    """The image the crop ``roi`` is searched in: with ``t.mask_others``, the bodies of the
    ``others`` that reach into the crop painted over, ``own``'s body kept."""
    if not t.mask_others:
        return image
    near = [p for p in others if _near(roi, p)]
    return mask_others(image, near, own) if near else image


def _remnant(a: Body, b: Body, remnant: float = REMNANT) -> bool:
    """Whether ``a`` is what the mask left of ``b`` (a pair of legs): ``INSIDE`` or more of
    ``a``'s keypoint box within ``b``'s, and ``a``'s box under ``remnant`` of ``b``'s size
    (diagonal). A person behind ``b`` found this way is not so small beside ``b``."""
    ba, bb = a.box(), b.box()
    if ba is None or bb is None:
        return False
    w = min(ba[2], bb[2]) - max(ba[0], bb[0])
    h = min(ba[3], bb[3]) - max(ba[1], bb[1])
    area = (ba[2] - ba[0]) * (ba[3] - ba[1])
    diag = np.hypot(ba[2] - ba[0], ba[3] - ba[1])
    small = diag < remnant * np.hypot(bb[2] - bb[0], bb[3] - bb[1])
    return bool(w > 0 and h > 0 and area > 0 and w * h >= INSIDE * area and small)


def _fields(body: Body) -> dict[str, np.ndarray]:
    return {"body_xy": body.xy, "body_conf": body.conf}


def same_place(a: Roi, b: Roi, fraction: float) -> bool:
    """Whether two body regions are one person's: their centres (the mid-hip, for regions
    of BlazePose's alignment) closer than ``fraction`` of the smaller region's side, and
    their sides within ``SAME_SIZE`` of each other. Region overlap cannot tell: a full-body
    region is a square about twice the person's height, so two people side by side have
    regions overlapping by half; and one person right behind another has the centre of the
    other's region, but a smaller one."""
    small = min(a.width, a.height, b.width, b.height)
    large = max(min(a.width, a.height), min(b.width, b.height))
    near = np.hypot(a.cx - b.cx, a.cy - b.cy) < fraction * small
    return bool(near and small >= SAME_SIZE * large)


def tile_squares(width: int, height: int) -> list[tuple[int, int, int]]:
    """``(x0, y0, side)`` pixels of the square tiles along the frame's long side (side the
    short side, neighbours overlapping by at least a quarter); none for a square frame.
    The detector sees the whole frame letterboxed to 224 px, where a person far away is a
    few pixels; each tile shows them ``long / short`` times larger."""
    side = min(width, height)
    long = max(width, height)
    if long - side < 0.1 * side:
        return []
    n = int(np.ceil((long - side) / (0.75 * side))) + 1
    starts = np.linspace(0, long - side, n).round().astype(int)
    if width >= height:
        return [(int(x), 0, side) for x in starts]
    return [(0, int(y), side) for y in starts]


def detect_everyone(
    nets: DefaultNetworks, image: np.ndarray, s: tr.DetectSettings, t: TrackerSettings
) -> list[bp.PersonDetection]:
    """The person detector's people on the whole frame, then (``t.tiles``) on each tile of
    :func:`tile_squares`; a tile's detection in the place of one already found
    (:func:`same_place`, ``covered_distance``) is that person again. Image pixels, the
    whole frame's first."""
    found = tr._detect_people(nets, image, s)
    if not t.tiles:
        return found
    rois = [bp.roi_from_detection(d) for d in found]
    h, w = image.shape[:2]
    for x0, y0, side in tile_squares(w, h):
        tile = np.ascontiguousarray(image[y0 : y0 + side, x0 : x0 + side])
        shift = np.array([x0, y0], np.float32)
        for d in tr._detect_people(nets, tile, s):
            moved = bp.PersonDetection(d.box + np.tile(shift, 2), d.keypoints + shift, d.score)
            roi = bp.roi_from_detection(moved)
            if any(same_place(roi, r, t.covered_distance) for r in rois):
                continue
            found.append(moved)
            rois.append(roi)
    return found


def _body_of(fields: dict[str, np.ndarray]) -> Body:
    return Body(
        roi_or_none(fields["track_body_roi"]),
        np.asarray(fields["body_xy"], np.float64),
        np.asarray(fields["body_conf"], np.float64),
    )


def find_people(
    nets: DefaultNetworks,
    image: np.ndarray,
    previous: dict[str, np.ndarray] | None,
    s: tr.DetectSettings,
    t: TrackerSettings,
    max_people: int,
) -> PeopleFound:
    """Steps 1-5 above for ``image`` (BGR uint8 ``(H, W, 3)``) after the ``previous``
    record (None, or a one-person record: start afresh)."""
    multi = previous is not None and is_multi(previous)
    prev = persons(previous) if multi else []
    lost = Lost.from_record(previous) if multi else Lost.none()
    next_id = int(previous["next_person_id"]) if multi else 0

    cands: list[_Candidate] = []
    kept: list[float] = []  # how well each tracked person's crop found that person again
    for pid, fields in prev:
        roi = roi_or_none(fields["track_body_roi"])
        if roi is None:
            continue
        others = [f for other, f in prev if other != pid]
        seen = _search_image(image, roi, others, fields, t)
        c = _candidate(nets, seen, roi, SOURCE_TRACKED, s)
        if c is not None:
            cands.append(c)
            kept.append(similarity(_body_of(fields), c.body, t))
    # Of two tracked crops that found one person (step 3), the one that found its own
    # person again keeps it: the other crop, of someone now hidden, found a neighbour.
    cands = [cands[i] for i in np.argsort(-np.asarray(kept), kind="stable")]
    # A tracked crop that found someone else again (a duplicate of a better-kept person),
    # and a person lost a moment ago, are the person behind someone: each is looked for
    # in its region again, with the people found painted over and nobody's body kept.
    # Where nobody overlaps that region the person left it (the detector looks anyway).
    unique = duplicates([c.body for c in cands], t)
    retry = [c.roi for i, c in enumerate(cands) if i not in unique]
    cands = [cands[i] for i in unique]
    retry += [
        roi_or_none(lost.roi[i]) for i in range(len(lost.ids)) if lost.frames[i] <= t.search_lost
    ]
    for roi in retry:
        if roi is None or not t.mask_others:
            continue
        seen = _search_image(image, roi, [_fields(c.body) for c in cands], None, t)
        c = None if seen is image else _candidate(nets, seen, roi, SOURCE_TRACKED, s)
        # Skip what the mask left of someone found (their legs): not the person behind.
        if c is not None and not any(_remnant(c.body, o.body) for o in cands):
            cands.append(c)
    # Where the tracked people are now: the regions of this frame's landmarks.
    tracked = [c.body.roi if c.body.roi is not None else c.roi for c in cands]
    detections = detect_everyone(nets, image, s, t)
    for det in detections:
        roi = bp.roi_from_detection(det)
        if any(same_place(roi, r, t.covered_distance) for r in tracked):
            continue
        c = _candidate(nets, image, roi, SOURCE_DETECTOR, s)
        if (
            c is not None
            and t.mask_others
            and any(len(duplicates([o.body, c.body], t)) == 1 for o in cands)
        ):
            # It found someone found already: search it again with them painted over, and
            # keep what it finds unless that lies within one of them (their remnants).
            seen = _search_image(image, roi, [_fields(o.body) for o in cands], None, t)
            c = None if seen is image else _candidate(nets, seen, roi, SOURCE_DETECTOR, s)
            # A detection is no tracked person hidden behind: whatever of it lies within
            # someone found, at any size, is what the mask left of them.
            if c is not None and any(_remnant(c.body, o.body, np.inf) for o in cands):
                c = None
        if c is not None:
            cands.append(c)
    cands = [cands[i] for i in duplicates([c.body for c in cands], t)]

    track_ids = [pid for pid, _ in prev] + [int(i) for i in lost.ids]
    tracks = [_body_of(f) for _, f in prev] + [
        Body(roi_or_none(lost.roi[i]), lost.body_xy[i], lost.body_conf[i])
        for i in range(len(lost.ids))
    ]
    match = associate(tracks, [c.body for c in cands], t)
    chosen = sorted(
        ((track_ids[match[i]], c) for i, c in enumerate(cands) if i in match), key=lambda p: p[0]
    )
    unmatched = [c for i, c in enumerate(cands) if i not in match]
    # A new person whose keypoints partly coincide with someone's found is a part of them
    # (a crop of their legs), not a person: the false tracks of a few frames it started.
    found = [c.body for _, c in chosen]
    kept_new = []
    for c in unmatched:
        if not any(part_of(c.body, o, t) for o in found):
            kept_new.append(c)
            found.append(c.body)
    unmatched = kept_new
    if max_people > 0:
        chosen = chosen[:max_people]
        unmatched = unmatched[: max_people - len(chosen)]
    for c in unmatched:
        chosen.append((next_id, c))
        next_id += 1

    prev_fields = dict(prev)
    people = [
        PersonFound(
            pid,
            tr.BodyFound(c.pose, c.roi, c.source, len(detections), 0),
            tr.TrackState.from_record(prev_fields.get(pid)),
        )
        for pid, c in chosen
    ]
    seen = {pid for pid, _ in chosen}
    ids, frames, xy, conf, rois = [], [], [], [], []
    for pid, fields in prev:
        if pid not in seen:
            ids.append(pid)
            frames.append(1)
            xy.append(fields["body_xy"])
            conf.append(fields["body_conf"])
            rois.append(fields["track_body_roi"])
    for i, pid in enumerate(lost.ids):
        if int(pid) not in seen and lost.frames[i] + 1 <= t.max_lost:
            ids.append(int(pid))
            frames.append(int(lost.frames[i]) + 1)
            xy.append(lost.body_xy[i])
            conf.append(lost.body_conf[i])
            rois.append(lost.roi[i])
    order = np.argsort(np.asarray(ids, np.int64), kind="stable")
    still_lost = Lost.none()
    if ids:
        still_lost = Lost(
            np.asarray(ids, np.int32)[order],
            np.asarray(frames, np.int32)[order],
            np.asarray(xy, np.float32)[order],
            np.asarray(conf, np.float32)[order],
            np.asarray(rois, np.float32)[order],
        )
    if len(people) > 1:
        log.debug("%d people in view: ids %s", len(people), [p.pid for p in people])
    return PeopleFound(people, still_lost, next_id, len(detections))
