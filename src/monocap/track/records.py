"""The person axis of fit and refine records (docs/format.md, "fit: several people").

Like a detect record of several people (:mod:`monocap.detect.people`), a fit record of
several people keeps today's flat layout for its *first* person (the lowest track id fitted
in the frame), so a reader of one person works unchanged, and adds

* ``person_ids (I,) int32``: the track id of every person fitted in the frame, ascending;
* ``extra_<field> (I - 1, ...)``: each per-person field (:data:`FIT_PERSON_FIELDS`) of the
  other people, in ``person_ids[1:]`` order. The per-stage and per-term lists may differ in
  length between people (a warm start skips the cold stages): their ``extra_`` stacks are
  padded to the longest, names with ``""``, numbers with NaN (costs, values) or 0 (counts).

Frame-level fields (names, camera, settings) are the first person's and hold for all.
Pure functions on dicts of arrays.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

# Every field of a fit record that belongs to one person; the others describe the frame.
FIT_PERSON_FIELDS: tuple[str, ...] = (
    "theta",
    "t",
    "phi",
    "sigma",
    "joints",
    "keypoints",
    "compared_keypoints",
    "term_names",
    "term_values",
    "reproj_px",
    "converged",
    "warm_start",
    "upper_body_only",
    "box_px",
    "stage_names",
    "stage_nfev",
    "stage_cost",
    "lr_swapped",
)
# A refine record's per-person fields: fit's and refine's own (docs/format.md, "refine").
REFINE_PERSON_FIELDS: tuple[str, ...] = (
    *FIT_PERSON_FIELDS,
    "refine_status",
    "n_tracked",
    "flow_median_px",
    "flow_photometric",
    "refine_window",
    "refine_cost",
    "refine_nfev",
)
# Name lists and the fields indexed by them, whose lengths may differ between people.
_RAGGED: dict[str, tuple[str, ...]] = {
    "term_names": ("term_values",),
    "stage_names": ("stage_nfev", "stage_cost"),
}
_PAD_OF = {f: name for name, fs in _RAGGED.items() for f in (name, *fs)}


def is_multi(rec: Mapping[str, np.ndarray]) -> bool:
    """Whether a fit or refine record has the person axis."""
    return "person_ids" in rec


def _pad(rows: list[np.ndarray], length: int) -> np.ndarray:
    """1-D arrays of one dtype padded to ``length`` and stacked (module docstring)."""
    out = []
    for r in rows:
        r = np.asarray(r)
        if r.dtype.kind in "US":
            fill = np.asarray("", r.dtype)
        elif r.dtype.kind == "f":
            fill = np.asarray(np.nan, r.dtype)
        else:
            fill = np.asarray(0, r.dtype)
        out.append(np.concatenate([r, np.full(length - len(r), fill, r.dtype)]))
    return np.stack(out)


def pack_fits(
    people: list[tuple[int, Mapping[str, np.ndarray]]],
    fields: tuple[str, ...] = FIT_PERSON_FIELDS,
) -> dict[str, np.ndarray]:
    """The record of a frame's fitted people ``[(track id, one-person fit record)]``, ids
    unique and ascending, at least one (module docstring); ``fields`` are the per-person
    ones (:data:`REFINE_PERSON_FIELDS` for refine records)."""
    ids = [pid for pid, _ in people]
    if not ids or ids != sorted(ids) or len(set(ids)) != len(ids):
        raise ValueError(f"person ids must be unique, ascending and not empty, got {ids}")
    first = people[0][1]
    rec = {k: np.asarray(v) for k, v in first.items()}
    others = [p for _, p in people[1:]]
    for f in fields:
        if f not in first:
            continue
        proto = np.asarray(first[f])
        rows = [np.asarray(p[f]).astype(proto.dtype) for p in others]
        if not rows:
            rec[f"extra_{f}"] = np.zeros((0, *proto.shape), proto.dtype)
        elif f in _PAD_OF:
            names = [np.asarray(p[_PAD_OF[f]]) for p in others]
            rec[f"extra_{f}"] = _pad(rows, max(len(n) for n in names))
        else:
            rec[f"extra_{f}"] = np.stack(rows)
    rec["person_ids"] = np.asarray(ids, np.int32)
    return rec


def fit_persons(rec: Mapping[str, np.ndarray]) -> list[tuple[int, dict[str, np.ndarray]]]:
    """``[(track id, one-person record)]`` of a fit or refine record, in id order. Each
    one-person record has the frame's fields and that person's flat fields (the padding of
    the ragged lists removed); a record without the person axis gives ``[(0, rec)]``."""
    if not is_multi(rec):
        return [(0, dict(rec))]
    ids = [int(i) for i in np.asarray(rec["person_ids"]).reshape(-1)]
    frame = {k: v for k, v in rec.items() if not k.startswith("extra_")}
    out = [(ids[0], frame)] if ids else []
    for k, pid in enumerate(ids[1:]):
        p = dict(frame)
        for key in rec:
            if key.startswith("extra_"):
                p[key.removeprefix("extra_")] = np.asarray(rec[key][k])
        for name, fields in _RAGGED.items():
            if name in p:
                keep = np.asarray(p[name]) != ""
                for f in (name, *fields):
                    if f in p:
                        p[f] = np.asarray(p[f])[keep]
        out.append((pid, p))
    return out


def fit_person(rec: Mapping[str, np.ndarray], person: int) -> dict[str, np.ndarray] | None:
    """Track ``person``'s one-person record of a fit or refine record; None when that person
    is not in it. A record without the person axis holds person 0 only."""
    for pid, p in fit_persons(rec):
        if pid == person:
            return p
    return None


def person_counts(records: list[Mapping[str, np.ndarray]]) -> dict[int, int]:
    """``{track id: frames}`` over records (each a record with ``person_ids``, or a
    one-person record counting as person 0)."""
    out: dict[int, int] = {}
    for rec in records:
        ids = np.asarray(rec["person_ids"]).reshape(-1) if is_multi(rec) else [0]
        for pid in ids:
            out[int(pid)] = out.get(int(pid), 0) + 1
    return out
