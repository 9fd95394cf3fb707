"""Where the body's POF targets come from: MediaPipe, the lifter, or both (``--pof-source``).

The paper's POF term for one part is ``w c (1 - P_hat . P)``. With two measurements of the
same part, MediaPipe's ``(d_m, c_m)`` and the lifter's ``(d_l, c_l)``, the sum of their terms is

    c_m (1 - d_m . P) + c_l (1 - d_l . P) = const + |v| (1 - (v / |v|) . P),
    v = c_m d_m + c_l d_l,

so fusing "both" is exact as one measurement with direction ``v / |v|`` and confidence
``|v|`` (:func:`fuse`): two sources that agree add their confidences, two that disagree
partly cancel. The lifter's confidences are scaled by ``lifter_weight`` first.

The lifter needs a window of frames around the one fitted: :class:`WindowLifter` reads the
detections of the neighbouring *selected* frames of the work directory (missing ones are
masked), so a frame's fit still depends only on detect results, and a shard can be fitted
alone; their detect fingerprints enter the frame's fingerprint (:meth:`WindowLifter.fingerprint`).
It also finds the frames whose left and right the detector swapped (:mod:`monocap.fit.swaps`,
over every selected frame's detections) and lifts them relabelled; their states enter the
fingerprint too.
"""

from __future__ import annotations

import enum
import hashlib
import logging
from collections import OrderedDict
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from monocap.fit import swaps
from monocap.fit.measurements import Measurements, Orientations
from monocap.lift import normalise as nz
from monocap.lift.runtime import Lifter
from monocap.stage import StageContext, format_ranges
from monocap.track.visibility import multi_fields, visible_person

log = logging.getLogger(__name__)


class PofSource(str, enum.Enum):
    """Which directions enter the body's POF term."""

    lifter = "lifter"
    mediapipe = "mediapipe"
    both = "both"


POF_SOURCES: tuple[str, ...] = tuple(s.value for s in PofSource)
# Chosen on VALIDATION sequences (docs/fit.md, "POF sources": the lifter alone measured best).
DEFAULT_POF_SOURCE = PofSource.lifter.value
# The detect fields the lifter reads from every frame of its window.
LIFT_FIELDS: tuple[str, ...] = ("body_xy", "body_conf", "feet_xy", "feet_conf")
# With several people: what the occlusion rule needs besides (monocap.track.visibility).
PERSON_LIFT_FIELDS: tuple[str, ...] = multi_fields(
    (*LIFT_FIELDS, "L_hand_xy", "L_hand_conf", "R_hand_xy", "R_hand_conf")
)
_CACHE_FRAMES = 64
# (work directory, person, swapped frames) already reported by a WindowLifter of this process.
_SAID: set[tuple[str, int | None, frozenset[int]]] = set()
_BATCH = 16  # windows lifted per network call when frames are asked for in order
# Parts whose lifter direction gives way to MediaPipe's where MediaPipe has one (lifter and
# both): the head's, neck -> nose and the eyes and ears (``skeleton.BODY_PARTS`` 12-16). The
# lifter's training poses tilt the head differently from the retargeted CMU clips fit is
# scored on (about 25 degrees of pitch): on the validation renders the lifter's neck -> nose
# is 28 degrees off, MediaPipe's 14, while the lifter is as good or better on the limbs;
# chosen on the validation sequences (docs/fit.md, "POF sources").
MEDIAPIPE_PARTS: tuple[int, ...] = (12, 13, 14, 15, 16)


def fuse(a: Orientations | None, b: Orientations | None) -> Orientations | None:
    """The one measurement equal to the sum of two parts' POF terms (module docstring).

    ``a``, ``b``: ``dirs (P, 3)``, ``conf (P,)`` (either may be None); rows with a non-finite
    or zero direction, or a non-positive confidence, count as absent.
    """
    if a is None or b is None:
        return a if b is None else b
    total = np.zeros_like(np.asarray(a.dirs, np.float64))
    for o in (a, b):
        d = np.asarray(o.dirs, np.float64)
        c = np.asarray(o.conf, np.float64)
        ok = np.isfinite(d).all(axis=1) & np.isfinite(c) & (c > 0)
        total += np.where(ok[:, None], c[:, None] * nz.unit(np.nan_to_num(d)), 0.0)
    norm = np.linalg.norm(total, axis=1)
    dirs = np.where(norm[:, None] > 1e-9, total / np.maximum(norm, 1e-9)[:, None], 0.0)
    return Orientations(dirs, np.where(norm > 1e-9, norm, 0.0))


def window_inputs(
    records: list[dict[str, np.ndarray] | None],
) -> tuple[np.ndarray, np.ndarray]:
    """The lifter's inputs from T detect records (None or lacking the body: masked).

    Returns uv ``(T, K, 2)`` pixels (NaN where missing) and conf ``(T, K)``.
    """
    t = len(records)
    uv = np.full((t, nz.N_KEYPOINTS, 2), np.nan)
    conf = np.zeros((t, nz.N_KEYPOINTS))
    for i, rec in enumerate(records):
        arrays = _usable(rec)
        if arrays is not None:
            uv[i], conf[i] = nz.stack_keypoints(*arrays)
    return uv, conf


def mask_outside(
    uv: np.ndarray, conf: np.ndarray, image_size: tuple[int, int] | None
) -> np.ndarray:
    """``conf (T, K)`` with 0 for keypoints ``uv (T, K, 2)`` pixels outside the image
    ``(W, H)`` (None: unchanged). The detector extrapolates keypoints beyond the border
    (upper-body shots: knees and feet below the image) with confidences up to 0.5 and errors
    of 0.2-1 person box (docs/lifter.md); the lifter was trained with such points missing."""
    conf = np.asarray(conf, np.float64)
    if image_size is None:
        return conf
    w, h = image_size
    u = np.nan_to_num(np.asarray(uv, np.float64), nan=-1.0)
    inside = (u[..., 0] >= 0) & (u[..., 0] < w) & (u[..., 1] >= 0) & (u[..., 1] < h)
    return np.where(inside, conf, 0.0)


_LIFT_SHAPES = {"body_xy": (18, 2), "body_conf": (18,), "feet_xy": (2, 3, 2), "feet_conf": (2, 3)}


def _usable(rec: dict[str, np.ndarray] | None) -> list[np.ndarray] | None:
    """The four LIFT_FIELDS of a detect record as float arrays, or None when any is absent,
    not numeric or of the wrong shape: a broken neighbour is masked, it fails no frame."""
    if rec is None:
        return None
    out = []
    for name in LIFT_FIELDS:
        value = rec.get(name)
        if value is None:
            return None
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            return None
        if arr.shape != _LIFT_SHAPES[name]:
            return None
        out.append(arr)
    return out


@lru_cache(maxsize=4)
def load_lifter(path: str | None = None) -> Lifter:
    """The lifter network (the shipped one for None), loaded once per process."""
    return Lifter(None if path is None else Path(path))


def file_digest(path: Path) -> str:
    """16 hex digits of a file's content (the network enters the fit's fingerprint)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


class WindowLifter:
    """The lifter over a work directory's detections, with a small cache of read frames."""

    def __init__(self, lifter: Lifter, lifter_weight: float = 1.0) -> None:
        self.lifter = lifter
        self.lifter_weight = float(lifter_weight)
        self.digest = file_digest(lifter.path)
        self._records: OrderedDict[tuple[int, int | None], tuple[np.ndarray, np.ndarray]] = (
            OrderedDict()
        )
        self._fingerprints: dict[int, str] = {}
        self._selected: tuple[int, ...] | None = None
        self._position: dict[int, int] = {}
        self._lifted: OrderedDict[tuple[int, int | None], Orientations | None] = OrderedDict()
        self._last: dict[int | None, int] = {}  # person -> the frame asked for last
        self._swapped: dict[int | None, frozenset[int]] = {}  # person -> swapped frames

    def swapped(self, ctx: StageContext, index: int | None, person: int | None = None) -> bool:
        """Whether frame ``index``'s left and right labels were swapped by the detector
        (:func:`monocap.fit.swaps.swap_states` over every selected frame's detections,
        read once): of the flat person (``person`` None) or of track ``person`` of records
        of several people, over that track's own frames (its occluded keypoints missing),
        so each person is relabelled on its own and every shard labels alike."""
        if index is None:
            return False
        if person not in self._swapped:
            self.neighbours(ctx, index)  # fills the selection
            have = set(ctx.work.frame_indices("detect"))
            frames = [i for i in self._selected if i in have]
            if person is None:
                recs = [ctx.load("detect", i, LIFT_FIELDS) for i in frames]
            else:
                got = [
                    (i, visible_person(ctx.load("detect", i, PERSON_LIFT_FIELDS), person))
                    for i in frames
                ]
                frames = [i for i, r in got if r is not None]
                recs = [r for _, r in got if r is not None]
            states = swaps.swap_states(*window_inputs(recs)) if recs else []
            found = frozenset(i for i, s in zip(frames, states, strict=True) if s)
            self._swapped[person] = found
            said = (str(ctx.work.root), person, found)
            if found and said not in _SAID:  # once per process, not per lifter
                _SAID.add(said)
                who = "" if person is None else f" person {person}:"
                log.warning(
                    "left and right swapped by the detector in%s %d of %d frames (%s): "
                    "relabelled before fitting",
                    who,
                    len(found),
                    len(frames),
                    format_ranges(found),
                )
        return index in self._swapped[person]

    def neighbours(self, ctx: StageContext, index: int) -> list[int | None]:
        """The T selected frame indices of ``index``'s window (None beyond the ends)."""
        if self._selected is None:
            self._selected = tuple(ctx.meta.selected())
            self._position = {i: p for p, i in enumerate(self._selected)}
        pos = self._position.get(index)
        if pos is None:
            return [index if o == 0 else None for o in self.lifter.offsets]
        n = len(self._selected)
        return [self._selected[pos + o] if 0 <= pos + o < n else None for o in self.lifter.offsets]

    def fingerprint(
        self, ctx: StageContext, index: int, people: tuple[int, ...] | None = None
    ) -> str:
        """The detect fingerprints of the window's frames, joined ("-" for missing ones),
        each marked with its left/right relabelling: of the flat person, or (``people``,
        track ids of records of several people) of each of those people."""
        parts = []
        for i in self.neighbours(ctx, index):
            if i is None:
                parts.append("-")
                continue
            fp = self._fingerprints.get(i)
            if fp is None:
                head = ctx.load("detect", i, ("fingerprint",))
                fp = "missing" if head is None else str(head["fingerprint"])
                self._fingerprints[i] = fp
            elif fp != "missing":
                # Cached, yet one of this frame's inputs: recorded as its upstream (status).
                ctx.reads[("detect", i)] = fp
            if people is None:
                parts.append(fp + ("~" if self.swapped(ctx, i) else ""))
            else:
                flipped = [str(p) for p in people if self.swapped(ctx, i, p)]
                parts.append(fp + ("~" + "+".join(flipped) if flipped else ""))
        return ",".join(parts)

    def _rows(
        self, ctx: StageContext, index: int | None, person: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``index``'s row of a window, :func:`window_inputs` of its lifter fields, of
        the flat person or (``person``, a track id of a record of several people) of that
        person with its occluded keypoints missing: uv ``(1, K, 2)``, conf ``(1, K)``; read
        and stacked once however many windows hold it."""
        if index is None:
            return window_inputs([None])
        key = (index, person)
        if key in self._records:
            self._records.move_to_end(key)
            return self._records[key]
        fields = LIFT_FIELDS if person is None else PERSON_LIFT_FIELDS
        rec = ctx.load("detect", index, fields)
        rows = window_inputs([rec if person is None else visible_person(rec, person)])
        if self.swapped(ctx, index, person):
            rows = swaps.mirror_rows(*rows)
        self._records[key] = rows
        if len(self._records) > _CACHE_FRAMES:
            self._records.popitem(last=False)
        return rows

    def orientations(
        self, ctx: StageContext, index: int, person: int | None = None
    ) -> Orientations | None:
        """The lifter's body part directions for frame ``index`` (None: nothing to lift),
        of the flat person or of track ``person`` (records of several people).

        Frames asked for in order (fit's chain, refine's windows) are lifted ahead in
        blocks of :data:`_BATCH`, one network call each (a third of the time per window);
        each window's result is the same, to the bit, as when lifted alone."""
        last = self._last.get(person)
        self._last[person] = index
        key = (index, person)
        if key in self._lifted:
            return self._lifted[key]
        pos = self._position_of(ctx, index)
        block = [index]
        if pos is not None and pos > 0 and last == self._selected[pos - 1]:
            block = list(self._selected[pos : pos + _BATCH])
        for i, got in zip(block, self._lift_many(ctx, block, person), strict=True):
            self._lifted[(i, person)] = got
            if len(self._lifted) > _CACHE_FRAMES:
                self._lifted.popitem(last=False)
        return self._lifted[key]

    def _position_of(self, ctx: StageContext, index: int) -> int | None:
        self.neighbours(ctx, index)  # fills the selection
        return self._position.get(index)

    def _lift_many(
        self, ctx: StageContext, indices: list[int], person: int | None
    ) -> list[Orientations | None]:
        """:meth:`Lifter.lift` of many windows in one network call (the same numbers)."""
        uv, conf = [], []
        for index in indices:
            rows = [self._rows(ctx, i, person) for i in self.neighbours(ctx, index)]
            u = np.concatenate([r[0] for r in rows])
            c = np.concatenate([r[1] for r in rows])
            uv.append(u)
            conf.append(mask_outside(u, c, ctx.meta.image_size))
        cam = ctx.meta.camera
        window, log_scale, rot, ok = nz.normalise(
            np.stack(uv), np.stack(conf), np.asarray((cam.fx, cam.fy, cam.cx, cam.cy), np.float64)
        )
        out: list[Orientations | None] = [None] * len(indices)
        rows = np.flatnonzero(ok)
        if not len(rows):
            return out
        net = self.lifter.run(window[rows], log_scale[rows])
        dirs = nz.unit(nz.to_camera(rot[rows], net["directions"].astype(np.float64)))
        conf_p = np.clip(net["confidence"].astype(np.float64), 0.0, 1.0)
        for k, row in enumerate(rows):
            out[row] = Orientations(dirs[k], conf_p[k] * self.lifter_weight)
        return out


def without_parts(
    lifted: Orientations | None, other: Orientations | None, parts: tuple[int, ...]
) -> tuple[Orientations | None, Orientations | None]:
    """``lifted`` without ``parts`` where ``other`` has them (finite direction, confidence
    above 0), and ``other`` reduced to those parts: two measurements whose sum (:func:`fuse`)
    takes those parts from ``other`` only. ``other`` None: ``(lifted, None)``."""
    if lifted is None or other is None or not parts:
        return lifted, None
    d = np.asarray(other.dirs, np.float64)
    c = np.asarray(other.conf, np.float64)
    has = np.zeros(len(c), dtype=bool)
    idx = np.asarray(parts, dtype=np.int64)
    has[idx] = np.isfinite(d[idx]).all(axis=1) & np.isfinite(c[idx]) & (c[idx] > 0)
    if not has.any():
        return lifted, None
    keep = Orientations(lifted.dirs, np.where(has, 0.0, np.asarray(lifted.conf, np.float64)))
    return keep, Orientations(np.where(has[:, None], d, 0.0), np.where(has, c, 0.0))


def apply_source(
    meas: Measurements,
    lifted: Orientations | None,
    source: str,
    mediapipe_parts: tuple[int, ...] = MEDIAPIPE_PARTS,
) -> Measurements:
    """``meas`` with its body POFs taken from ``source`` (a :class:`PofSource` value); the
    lifter's ``mediapipe_parts`` are replaced by MediaPipe's where it has them."""
    src = PofSource(source)
    if src is PofSource.mediapipe:
        return meas
    pofs = dict(meas.pofs)
    mp = meas.pofs.get("body")
    if src is PofSource.lifter:
        lifted, head = without_parts(lifted, mp, mediapipe_parts)
        body = lifted if head is None else fuse(lifted, head)
    else:
        body = fuse(mp, without_parts(lifted, mp, mediapipe_parts)[0])
    if body is None:
        pofs.pop("body", None)
    else:
        pofs["body"] = body
    return replace(meas, pofs=pofs)
