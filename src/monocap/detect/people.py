"""The person axis of a detect record (``--max-people N``, docs/multi.md, docs/format.md).

A record of one person (``--max-people 1``, the default) is today's flat layout. A record
of several people keeps that flat layout for its *first* person (the lowest track id in the
frame), so every reader of person 0 (fit, refine, export) works unchanged, and adds:

* ``person_ids (I,) int32``: the track id of every person in the frame, ascending (the
  first is the flat fields' person); empty when nobody is in view;
* ``extra_<field> (I - 1, ...)``: every per-person field (:data:`PERSON_FIELDS`) of the
  other people, stacked in ``person_ids[1:]`` order;
* the tracker's memory of people out of view (``lost_*``) and the next id to hand out.

``I`` is the person axis (people in one frame). Pure functions on dicts of arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monocap.skeleton import Group

_PARTS = (Group.body.record_prefix, Group.L_hand.record_prefix, Group.R_hand.record_prefix)
_PART_SUFFIXES = (
    "xy",
    "conf",
    "dir",
    "dir_conf",
    "S",
    "L",
    "map_to_image",
    "roi",
    "presence",
)
# Every field of a detect record that describes one person (the rest describe the frame).
PERSON_FIELDS: tuple[str, ...] = (
    "presence",
    "body_source",
    "track_age",
    *(f"{p}_{s}" for p in _PARTS for s in _PART_SUFFIXES),
    *(f"track_{p}_roi" for p in _PARTS),
    "body_landmarks",
    "body_landmarks_conf",
    "body_world",
    "feet_xy",
    "feet_conf",
    "face_xy",
    "face_conf",
    "face_mesh",
    "face_roi",
    "track_face_roi",
    "face_presence",
)
K_BODY_XY = 18  # rows of body_xy (skeleton.BODY_KEYPOINTS), for the lost tracks' memory


@dataclass(frozen=True)
class Lost:
    """A track out of view: ``ids (L,) int32``, ``frames (L,) int32`` since last seen,
    ``body_xy (L, 18, 2) float32`` image pixels and ``body_conf (L, 18)`` when last seen,
    ``roi (L, 5) float32`` its last body region."""

    ids: np.ndarray
    frames: np.ndarray
    body_xy: np.ndarray
    body_conf: np.ndarray
    roi: np.ndarray

    @staticmethod
    def none() -> Lost:
        return Lost(
            np.zeros(0, np.int32),
            np.zeros(0, np.int32),
            np.zeros((0, K_BODY_XY, 2), np.float32),
            np.zeros((0, K_BODY_XY), np.float32),
            np.zeros((0, 5), np.float32),
        )

    def fields(self) -> dict[str, np.ndarray]:
        return {
            "lost_ids": self.ids.astype(np.int32),
            "lost_frames": self.frames.astype(np.int32),
            "lost_body_xy": self.body_xy.astype(np.float32),
            "lost_body_conf": self.body_conf.astype(np.float32),
            "lost_roi": self.roi.astype(np.float32),
        }

    @staticmethod
    def from_record(rec: dict[str, np.ndarray]) -> Lost:
        if "lost_ids" not in rec:
            return Lost.none()
        return Lost(
            np.asarray(rec["lost_ids"], np.int32),
            np.asarray(rec["lost_frames"], np.int32),
            np.asarray(rec["lost_body_xy"], np.float32),
            np.asarray(rec["lost_body_conf"], np.float32),
            np.asarray(rec["lost_roi"], np.float32),
        )


def is_multi(rec: dict[str, np.ndarray]) -> bool:
    """Whether a detect record has the person axis (written with ``--max-people`` != 1)."""
    return "person_ids" in rec


def persons(rec: dict[str, np.ndarray]) -> list[tuple[int, dict[str, np.ndarray]]]:
    """``[(track id, that person's flat fields)]`` of a detect record, in id order.

    A one-person record gives ``[(0, rec)]`` when its person is present (presence > 0) and
    ``[]`` otherwise, so readers handle both layouts alike.
    """
    if not is_multi(rec):
        return [(0, rec)] if float(rec.get("presence", 0.0)) > 0 else []
    ids = [int(i) for i in np.asarray(rec["person_ids"]).reshape(-1)]
    if not ids:
        return []
    out = [(ids[0], {f: rec[f] for f in PERSON_FIELDS if f in rec})]
    for k, pid in enumerate(ids[1:]):
        out.append((pid, {f: rec[f"extra_{f}"][k] for f in PERSON_FIELDS if f"extra_{f}" in rec}))
    return out


def pack(
    people: list[tuple[int, dict[str, np.ndarray]]],
    empty: dict[str, np.ndarray],
    lost: Lost,
    next_id: int,
) -> dict[str, np.ndarray]:
    """The record of a frame's people ``[(id, flat record of that person)]`` (ascending ids).

    ``empty`` is the flat record of a frame without a person (frame-level fields included,
    e.g. ``people``); it gives the frame fields and, when nobody is in view, the flat person
    fields and the shapes of the (then empty) ``extra_*`` stacks.
    """
    ids = [pid for pid, _ in people]
    if ids != sorted(ids) or len(set(ids)) != len(ids):
        raise ValueError(f"person ids must be unique and ascending, got {ids}")
    first = people[0][1] if people else empty
    rec = {k: v for k, v in empty.items() if k not in PERSON_FIELDS}
    rec.update({f: first[f] for f in PERSON_FIELDS})
    for f in PERSON_FIELDS:
        proto = np.asarray(empty[f])
        rows = [np.asarray(p[f], proto.dtype) for _, p in people[1:]]
        rec[f"extra_{f}"] = np.stack(rows) if rows else np.zeros((0, *proto.shape), proto.dtype)
    rec["person_ids"] = np.asarray(ids, np.int32)
    rec["next_person_id"] = np.int32(next_id)
    rec.update(lost.fields())
    return rec


def person_box(person: dict[str, np.ndarray], min_conf: float = 0.3) -> np.ndarray | None:
    """``(4,) float64`` x0, y0, x1, y1 pixels: the box of a person's BlazePose landmarks of
    visibility >= ``min_conf`` (all finite ones when fewer than 4 are); None without any."""
    xy = np.asarray(person["body_landmarks"], np.float64)
    conf = np.asarray(person["body_landmarks_conf"], np.float64)
    finite = np.isfinite(xy).all(axis=1)
    keep = finite & (conf >= min_conf)
    if keep.sum() < 4:
        keep = finite
    if not keep.any():
        return None
    return np.concatenate([xy[keep].min(axis=0), xy[keep].max(axis=0)])
