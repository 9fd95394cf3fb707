"""Whole-person left/right swaps of the detector, found over the sequence and undone.

The default detector sometimes takes a person facing the camera for one facing away: every
left keypoint lands on the right one and the reverse, at full confidence, for runs of frames
(docs/lifter.md, "The detector's failure modes"). One frame cannot show it (a person and
their mirror image seen from behind project alike), but the sequence does: where the labels
flip, each left keypoint jumps onto the right one between two frames.

Each frame with a body gets a state s_f (0: as detected, 1: its left and right labels
exchanged), chosen for the whole selection at once by dynamic programming (Viterbi) to
minimise::

    sum_f  FLIP_COST s_f + BACK_COST back_f(s_f)  +  sum_f  d(f, s_f; f', s_f')

with f' the next frame that has a body and ``d`` the mean distance, in person boxes, between
the two frames' paired (left/right) keypoints under those labels (:func:`pair_distance`). A
run of mislabelled frames costs two jumps of about a shoulder width each as detected and
almost nothing relabelled, so it is relabelled when shorter than about
``jump / FLIP_COST`` frames; a long run, or a sequence with one jump, is left as detected.
``back_f`` (0..1) is how far the labelled frame shows a person facing away (their left
shoulder and hip on the image's left, :func:`facing`): the detector's swaps measured on the
validation renders all turned people facing the camera into people facing away, none the
reverse, so of two labellings otherwise alike the one facing the camera wins, and only a
frame detected as clearly facing away may be relabelled (:data:`MAX_FACING`).

A frame's state depends only on detect records (those of every selected frame), never on the
order frames are fitted; fit puts the states of a frame's lifter window into its fingerprint.
Keypoint layout: the lifter's 24 (:data:`monocap.lift.normalise.KEYPOINT_NAMES`).
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from monocap import skeleton
from monocap.fit.measurements import Keypoints2D, Measurements, Orientations
from monocap.lift import normalise as nz
from monocap.skeleton import Group

log = logging.getLogger(__name__)

# Cost of relabelling one frame, in person boxes of keypoint travel: a run is relabelled
# when its two jumps (0.2-0.3 box each on the validation renders) cost more than this times
# its length. Chosen on the validation renders (docs/fit.md, "Left/right swaps").
FLIP_COST = 0.01
# Cost of a frame labelled as a person facing away (fully), against one facing the camera.
BACK_COST = 0.005
# Shoulder (and hip) spread, in boxes, at which a frame counts as fully facing one way.
FACING_SPREAD = 0.1
# Only a frame detected as a person clearly facing away (facing() at most this) is ever
# relabelled: every swap on the validation renders was one (-0.6 to -1.0), and on the
# noisier real clip without ground truth (Sports2D) such a bound removed 18 of the 21
# one-to-three-frame relabellings a free choice made, all of side-on, front-facing frames.
MAX_FACING = -0.5
# The keypoints that have a left/right partner, and each keypoint's partner.
PAIRED: np.ndarray = np.flatnonzero(nz.MIRROR != np.arange(nz.N_KEYPOINTS))
MIRROR: np.ndarray = nz.MIRROR
_N_BODY = len(skeleton.BODY_KEYPOINTS)
BODY_MIRROR: np.ndarray = MIRROR[:_N_BODY]
_PARTS = [tuple(int(v) for v in p) for p in skeleton.parts_array(skeleton.BODY_PARTS)]
# Body part p of the mirrored person is part PART_MIRROR[p] of the detected one.
PART_MIRROR: np.ndarray = np.asarray(
    [_PARTS.index((int(BODY_MIRROR[a]), int(BODY_MIRROR[b]))) for a, b in _PARTS], np.int64
)
_N = nz.KEYPOINT_NAMES.index
_SIDES = ((_N("L_shoulder"), _N("R_shoulder")), (_N("L_hip"), _N("R_hip")))


def _seen(uv: np.ndarray, conf: np.ndarray) -> np.ndarray:
    return (np.asarray(conf) >= nz.MIN_CONF) & np.isfinite(uv).all(axis=-1)


def person_box(uv: np.ndarray, conf: np.ndarray) -> float:
    """The larger side (pixels) of the box round the confident keypoints of ``uv (K, 2)``;
    NaN with fewer than two."""
    ok = _seen(uv, conf)
    if ok.sum() < 2:
        return float("nan")
    pts = uv[ok]
    return float((pts.max(axis=0) - pts.min(axis=0)).max())


def pair_distance(
    uv_a: np.ndarray, conf_a: np.ndarray, uv_b: np.ndarray, conf_b: np.ndarray, box: float
) -> float:
    """Mean distance (boxes of ``box`` px) between the paired keypoints seen in both frames,
    ``uv (K, 2)`` px and ``conf (K,)``, weighted by the lower confidence; NaN with fewer
    than two in common."""
    ok = _seen(uv_a, conf_a)[PAIRED] & _seen(uv_b, conf_b)[PAIRED]
    if ok.sum() < 2 or not box > 0:
        return float("nan")
    idx = PAIRED[ok]
    w = np.minimum(conf_a[idx], conf_b[idx])
    d = np.linalg.norm(uv_a[idx] - uv_b[idx], axis=1)
    return float(np.sum(w * d) / np.sum(w) / box)


def facing(uv: np.ndarray, conf: np.ndarray, box: float) -> float:
    """How far ``uv (K, 2)`` shows a person facing the camera (+1: their left shoulder and
    hip well right of the right ones in the image) or facing away (-1); 0 when side on or
    unseen."""
    spread = []
    for left, right in _SIDES:
        if _seen(uv[[left, right]], conf[[left, right]]).all():
            spread.append(uv[left, 0] - uv[right, 0])
    if not spread or not box > 0:
        return 0.0
    return float(np.clip(np.mean(spread) / (FACING_SPREAD * box), -1.0, 1.0))


def swap_states(
    uv: np.ndarray,
    conf: np.ndarray,
    flip_cost: float = FLIP_COST,
    back_cost: float = BACK_COST,
    max_facing: float = MAX_FACING,
) -> np.ndarray:
    """``(F,) bool``: which frames' left and right labels to exchange (module docstring).

    ``uv (F, K, 2)`` pixels (NaN where missing) and ``conf (F, K)`` in the lifter's keypoint
    order, frames in the selection's order; frames with fewer than two confident keypoints
    are False and skipped (their neighbours are compared across them).
    """
    uv = np.asarray(uv, np.float64)
    conf = np.asarray(conf, np.float64)
    f = len(uv)
    out = np.zeros(f, dtype=bool)
    boxes = np.array([person_box(uv[i], conf[i]) for i in range(f)])
    frames = np.flatnonzero(np.isfinite(boxes) & (boxes > 0))
    if not len(frames):
        return out
    mir_uv, mir_conf = uv[:, MIRROR], conf[:, MIRROR]
    # Unary costs (n, 2): relabelling, and facing away once labelled.
    unary = np.zeros((len(frames), 2))
    for k, i in enumerate(frames):
        face = facing(uv[i], conf[i], boxes[i])
        unary[k, 0] = back_cost * (1.0 - face) / 2.0
        unary[k, 1] = flip_cost + back_cost * (1.0 + face) / 2.0
        if face > max_facing:
            unary[k, 1] = np.inf
    total = unary[0].copy()
    back = np.zeros((len(frames), 2), dtype=np.int64)
    for k in range(1, len(frames)):
        a, b = frames[k - 1], frames[k]
        box = 0.5 * (boxes[a] + boxes[b])
        same = pair_distance(uv[a], conf[a], uv[b], conf[b], box)
        cross = pair_distance(uv[a], conf[a], mir_uv[b], mir_conf[b], box)
        if not (np.isfinite(same) and np.isfinite(cross)):
            same = cross = 0.0  # nothing to compare: no evidence either way
        pair = np.array([[same, cross], [cross, same]])  # [state of a, state of b]
        cand = total[:, None] + pair
        back[k] = np.argmin(cand, axis=0)
        total = cand[back[k], (0, 1)] + unary[k]
    state = int(np.argmin(total))
    for k in range(len(frames) - 1, -1, -1):
        out[frames[k]] = bool(state)
        state = int(back[k, state])
    return out


def mirror_rows(uv: np.ndarray, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``uv (..., K, 2)`` and ``conf (..., K)`` (lifter order) with left and right exchanged."""
    return uv[..., MIRROR, :], conf[..., MIRROR]


def _swap_group(out: dict, left: Group, right: Group) -> None:
    """Exchange two groups of a dict in place (a missing one leaves the other's side empty)."""
    a, b = out.pop(left, None), out.pop(right, None)
    if b is not None:
        out[left] = b
    if a is not None:
        out[right] = a


def unswap(meas: Measurements) -> Measurements:
    """``meas`` of a frame whose detector swapped left and right, relabelled.

    Body keypoints and the feet and hand groups exchange sides. The body's POFs (MediaPipe's
    3D, which took the person for one facing away) exchange parts and are reflected through
    the image plane (z negated), which turns that person round; the hands' POFs exchange
    sides only (each comes from its own crop of the image). The face is its own detection.
    """
    kps = dict(meas.keypoints)
    body = kps.get(Group.body)
    if body is not None:
        kps[Group.body] = Keypoints2D(body.uv[BODY_MIRROR], body.conf[BODY_MIRROR])
    _swap_group(kps, Group.L_foot, Group.R_foot)
    _swap_group(kps, Group.L_hand, Group.R_hand)
    pofs = dict(meas.pofs)
    bp = pofs.get(Group.body)
    if bp is not None:
        dirs = np.asarray(bp.dirs, np.float64)[PART_MIRROR] * np.array([1.0, 1.0, -1.0])
        pofs[Group.body] = Orientations(dirs, np.asarray(bp.conf)[PART_MIRROR])
    _swap_group(pofs, Group.L_hand, Group.R_hand)
    return replace(meas, keypoints=kps, pofs=pofs)
