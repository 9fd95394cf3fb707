"""Which of a person's detected keypoints another person hides (docs/multi.md, "Visibility").

With several people in a frame, a hand or a knee of a person behind another is either not
detected or, worse, detected on the person in front (the crops overlap and the networks
find the nearer body's limb). Fitting it would pull the person behind onto the other body,
so such a keypoint counts as **missing** (confidence 0) for the person behind. The rule is
deliberately simple and uses only the frame's detections:

* each person's **body** is a set of capsules: the segments of its skeleton between
  confident keypoints (the body's bones, the torso's sides, diagonals and midline, the
  feet, the hands' bones), each widened by ``LIMB_RADIUS`` of the person's size (the longer
  side of the box of its confident body and feet keypoints), roughly its silhouette;
* of two people, the **nearer** is the one whose box reaches lower in the image (on a
  common floor the feet of the nearer person are lower), and where the two bottoms are
  within ``SAME_BOTTOM`` of the taller box's height, the one with the taller box;
* a keypoint of person A is **occluded** when it lies on the body of a nearer person B,
  or within ``CLAIM_FRACTION`` of B's size of one of B's own confident keypoints of the
  same group kind (both detections claim that image point; the nearer one keeps it).

A box would not do: a person kicking or reaching spans a box that holds a whole other
person standing beside them, in full view (Pose2Sim's two-person scene).

A body or hand part's orientation (POF) measurement goes with its keypoints: a part with an
occluded end is missing too. Pure functions on the flat per-person dicts of
:func:`monocap.detect.people.persons`; arrays are copied, never changed in place.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from monocap import skeleton
from monocap.detect.people import is_multi, persons
from monocap.skeleton import Group

# Half the width of a person's limbs (fraction of its size, the longer side of its keypoint
# box: about 10 cm of a standing person), with a margin for the keypoints' error.
LIMB_RADIUS = 0.06
# Bottoms closer than this (fraction of the taller box's height) do not decide who is nearer.
SAME_BOTTOM = 0.05
# Two people's keypoints of one kind this close (fraction of the nearer one's size) are
# the same image point claimed twice.
CLAIM_FRACTION = 0.03
# Keypoints at or above this confidence make a person's box and can claim a point.
BOX_MIN_CONF = 0.2

# (xy field, conf field, kind): the keypoint fields the fitter reads. Hands of either side
# are one kind (the left hand of one person may be claimed as another's right hand).
KEYPOINT_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("body_xy", "body_conf", "body"),
    ("L_hand_xy", "L_hand_conf", "hand"),
    ("R_hand_xy", "R_hand_conf", "hand"),
    ("feet_xy", "feet_conf", "feet"),
    ("face_xy", "face_conf", "face"),
)
# Orientation fields whose parts follow their keypoints: conf field -> (keypoint conf
# field, (P, 2) parent/child rows).
_PART_FIELDS: dict[str, tuple[str, np.ndarray]] = {
    f"{g.record_prefix}_dir_conf": (f"{g.record_prefix}_conf", skeleton.parts_array(g.parts))
    for g in (Group.body, Group.L_hand, Group.R_hand)
}
# The body's capsules: its bones, then the torso's sides, diagonals and midline (neck to
# mid-hip is drawn as neck to each hip and the hips' segment), rows of BODY_KEYPOINTS.
_TORSO = ((2, 5), (8, 11), (2, 8), (5, 11), (2, 11), (5, 8))
_BODY_SEGMENTS = np.concatenate([skeleton.parts_array(skeleton.BODY_PARTS), np.array(_TORSO)])
_HAND_SEGMENTS = skeleton.parts_array(Group.L_hand.parts)
# feet_xy rows (big toe, small toe, heel) joined to the body's ankle (10 right, 13 left).
_FOOT_ANKLE = {0: 13, 1: 10}
# The box is made of these: the body's own extent. A hand crop may find its hand on someone
# else (that point is then claimed twice, see above), so the hands do not stretch the box;
# the face adds nothing the body's head points do not.
_BOX_FIELDS = ("body", "feet")


def _points(person: Mapping[str, np.ndarray], xy: str, conf: str) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 2)`` float64 pixels and ``(N,)`` confidences of one field (empty when absent)."""
    if xy not in person or conf not in person:
        return np.zeros((0, 2)), np.zeros(0)
    p = np.asarray(person[xy], np.float64).reshape(-1, 2)
    c = np.nan_to_num(np.asarray(person[conf], np.float64).reshape(-1), nan=0.0)
    if len(c) != len(p):
        return np.zeros((0, 2)), np.zeros(0)
    return p, c


def _confident(person: Mapping[str, np.ndarray], kinds: tuple[str, ...]) -> np.ndarray:
    """``(N, 2)`` pixels of the person's confident, finite keypoints of these kinds."""
    out = [np.zeros((0, 2))]
    for xy, conf, kind in KEYPOINT_FIELDS:
        if kind in kinds:
            p, c = _points(person, xy, conf)
            out.append(p[(c >= BOX_MIN_CONF) & np.isfinite(p).all(axis=1)])
    return np.concatenate(out)


def keypoint_box(person: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """``(4,)`` x0, y0, x1, y1 pixels: the extent of the person's confident body and feet
    keypoints, unpadded; None with fewer than two such keypoints."""
    pts = _confident(person, _BOX_FIELDS)
    if len(pts) < 2:
        return None
    return np.concatenate([pts.min(axis=0), pts.max(axis=0)])


def is_nearer(b: np.ndarray, a: np.ndarray) -> bool:
    """Whether the person of box ``b`` is nearer the camera than the one of box ``a``
    (module docstring: the lower bottom, or the taller box when the bottoms are level)."""
    ha, hb = a[3] - a[1], b[3] - b[1]
    if abs(b[3] - a[3]) > SAME_BOTTOM * max(ha, hb, 1.0):
        return bool(b[3] > a[3])
    return bool(hb > ha)


def segments(person: Mapping[str, np.ndarray]) -> np.ndarray:
    """``(N, 2, 2)`` pixels: the person's capsule axes between confident keypoints."""
    out = [np.zeros((0, 2, 2))]
    body, bc = _points(person, "body_xy", "body_conf")
    ok = (bc >= BOX_MIN_CONF) & np.isfinite(body).all(axis=1)
    if len(body) == len(skeleton.BODY_KEYPOINTS):
        seg = _BODY_SEGMENTS[ok[_BODY_SEGMENTS].all(axis=1)]
        out.append(body[seg])
        feet, fc = _points(person, "feet_xy", "feet_conf")
        if len(feet) == 6:
            for side, ankle in _FOOT_ANKLE.items():
                for k in range(3):
                    p = feet[3 * side + k]
                    if ok[ankle] and fc[3 * side + k] >= BOX_MIN_CONF and np.isfinite(p).all():
                        out.append(np.stack([body[ankle], p])[None])
    for hand in ("L_hand", "R_hand"):
        hp, hc = _points(person, f"{hand}_xy", f"{hand}_conf")
        if len(hp) == int(_HAND_SEGMENTS.max()) + 1:
            good = (hc >= BOX_MIN_CONF) & np.isfinite(hp).all(axis=1)
            out.append(hp[_HAND_SEGMENTS[good[_HAND_SEGMENTS].all(axis=1)]])
    return np.concatenate(out)


def _distance_to(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """``(N,)`` pixels from each point ``(N, 2)`` to the nearest segment ``(M, 2, 2)``
    (inf without segments)."""
    if len(segments) == 0 or len(points) == 0:
        return np.full(len(points), np.inf)
    a, b = segments[None, :, 0], segments[None, :, 1]
    ab = b - a
    t = np.einsum("nmk,nmk->nm", points[:, None] - a, ab) / np.maximum(
        np.einsum("nmk,nmk->nm", ab, ab), 1e-9
    )
    closest = a + np.clip(t, 0.0, 1.0)[..., None] * ab
    return np.linalg.norm(points[:, None] - closest, axis=2).min(axis=1)


def occluded(people: list[Mapping[str, np.ndarray]]) -> list[dict[str, np.ndarray]]:
    """Per person, ``{conf field: bool mask of its shape}``: True where another, nearer
    person hides that keypoint (module docstring). Fields a person lacks are left out."""
    boxes = [keypoint_box(p) for p in people]
    bodies = [segments(p) for p in people]
    out: list[dict[str, np.ndarray]] = []
    for a, person in enumerate(people):
        masks: dict[str, np.ndarray] = {}
        for xy, conf, _ in KEYPOINT_FIELDS:
            if xy in person and conf in person:
                masks[conf] = np.zeros(np.shape(person[conf]), bool)
        out.append(masks)
        if boxes[a] is None:
            continue
        for b, other in enumerate(people):
            box = boxes[b]
            if b == a or box is None or not is_nearer(box, boxes[a]):
                continue
            size = max(box[2] - box[0], box[3] - box[1], 1.0)
            for xy, conf, kind in KEYPOINT_FIELDS:
                if conf not in masks:
                    continue
                p, _ = _points(person, xy, conf)
                finite = np.isfinite(p).all(axis=1)
                q = np.nan_to_num(p)
                hidden = finite & (_distance_to(q, bodies[b]) <= LIMB_RADIUS * size)
                theirs = _confident(other, (kind,))
                if len(theirs):
                    dist = np.linalg.norm(q[:, None, :] - theirs[None, :, :], axis=2).min(axis=1)
                    hidden |= finite & (dist <= CLAIM_FRACTION * size)
                masks[conf] |= hidden.reshape(masks[conf].shape)
    return out


def visible(people: list[Mapping[str, np.ndarray]]) -> list[dict[str, np.ndarray]]:
    """Copies of the people's flat fields with every occluded keypoint's confidence set to 0,
    and the orientation confidence of every part with an occluded end (module docstring)."""
    out = []
    for person, masks in zip(people, occluded(people), strict=True):
        p = dict(person)
        for conf, mask in masks.items():
            if mask.any():
                p[conf] = np.where(mask, 0, np.asarray(person[conf])).astype(
                    np.asarray(person[conf]).dtype
                )
        for dir_conf, (conf, parts) in _PART_FIELDS.items():
            mask = masks.get(conf)
            if dir_conf not in p or mask is None or not mask.any():
                continue
            dc = np.asarray(p[dir_conf])
            if dc.shape != (len(parts),) or mask.ndim != 1 or len(mask) <= int(parts.max()):
                continue
            hidden = mask[parts[:, 0]] | mask[parts[:, 1]]
            p[dir_conf] = np.where(hidden, 0, dc).astype(dc.dtype)
        out.append(p)
    return out


def multi_fields(fields: tuple[str, ...]) -> tuple[str, ...]:
    """``fields`` of a detect record together with their other people's ``extra_`` stacks
    and ``person_ids``: what to load to read those fields of every person."""
    return (*fields, *(f"extra_{f}" for f in fields), "person_ids")


def visible_people(rec: Mapping[str, np.ndarray]) -> list[tuple[int, dict[str, np.ndarray]]]:
    """``[(track id, flat fields)]`` of a detect record of several people, each person's
    occluded keypoints set missing (:func:`visible`); a record without the person axis
    gives ``[(0, rec)]`` unchanged (one person hides nobody)."""
    if not is_multi(rec):
        return [(0, dict(rec))]
    people = persons(dict(rec))
    return list(zip([pid for pid, _ in people], visible([p for _, p in people]), strict=True))


def visible_person(rec: Mapping[str, np.ndarray] | None, person: int) -> dict | None:
    """Track ``person``'s flat fields in a detect record, occluded keypoints missing; None
    when the record is None or that person is not in it."""
    if rec is None:
        return None
    for pid, p in visible_people(rec):
        if pid == person:
            return p
    return None


def visibility_settings() -> dict[str, float]:
    """The rule's constants, for the fingerprints of results that depend on them."""
    return {
        "limb_radius": LIMB_RADIUS,
        "same_bottom": SAME_BOTTOM,
        "claim_fraction": CLAIM_FRACTION,
        "box_min_conf": BOX_MIN_CONF,
    }
