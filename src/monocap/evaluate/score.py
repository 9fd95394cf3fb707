"""Score predictions against ground truth: 3D and 2D errors, smoothness, detection rates.

All in the standard layout of :mod:`monocap.evaluate.groundtruth`. Errors are computed per
*unit* and reported per *group*:

==========  ==============================  =====================================
group       units (points scored)           root for MPJPE / acceleration
==========  ==============================  =====================================
body        body: the 18 COCO keypoints      mid-hip (R_hip, L_hip)
hands       L_hand, R_hand: 21 each         that hand's wrist
feet        feet: toes and heels (6)        mid-hip
face        face: 30 points                 the face points' centroid
==========  ==============================  =====================================

PA-MPJPE aligns each unit and frame by its own similarity transform (Procrustes). PCK
counts a 2D point correct within a fraction of the ground truth's box of its unit in that
frame (its longer side): 0.1 for body and feet (box of the body keypoints), 0.2 per hand,
0.1 for the face. A keypoint counts as detected when detect gives it confidence >= 0.2;
detection rates are given over the true points inside the image and, where the ground
truth says which are visible (gt.npz ``visible``, COCO flag 2), over the visible ones.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np

from monocap.evaluate import metrics
from monocap.evaluate.groundtruth import INDEX, SLICES, GroundTruth
from monocap.evaluate.predictions import Predictions

DETECT_MIN_CONF = 0.2
_HIPS = (INDEX["body/R_hip"], INDEX["body/L_hip"])


def _range(group: str) -> tuple[int, ...]:
    sl = SLICES[group]
    return tuple(range(sl.start, sl.stop))


@dataclass(frozen=True)
class Unit:
    """Points scored together: ``points`` and the ``root`` averaged for alignment, indices
    into the standard layout; ``box`` the points whose 2D box scales PCK's threshold."""

    name: str
    points: tuple[int, ...]
    root: tuple[int, ...]
    box: tuple[int, ...]
    pck_fraction: float


UNITS: dict[str, Unit] = {
    "body": Unit("body", _range("body"), _HIPS, _range("body"), 0.1),
    "feet": Unit("feet", _range("L_foot") + _range("R_foot"), _HIPS, _range("body"), 0.1),
    "L_hand": Unit("L_hand", _range("L_hand"), (SLICES["L_hand"].start,), _range("L_hand"), 0.2),
    "R_hand": Unit("R_hand", _range("R_hand"), (SLICES["R_hand"].start,), _range("R_hand"), 0.2),
    "face": Unit("face", _range("face"), _range("face"), _range("face"), 0.1),
}
GROUPS: dict[str, tuple[str, ...]] = {
    "body": ("body",),
    "hands": ("L_hand", "R_hand"),
    "feet": ("feet",),
    "face": ("face",),
}


@dataclass(frozen=True)
class GroupScore:
    """One group's numbers (NaN where not measurable). 3D in mm, accelerations in
    mm/frame^2, 2D in pixels; ``*_points`` count the point-frames that were scored."""

    mpjpe_mm: float = float("nan")
    pa_mpjpe_mm: float = float("nan")
    accel_error_mm: float = float("nan")
    jitter_mm: float = float("nan")
    jitter_gt_mm: float = float("nan")
    root_error_mm: float = float("nan")
    points_3d: int = 0
    error_2d_px: float = float("nan")
    pck: float = float("nan")
    points_2d: int = 0
    detect_error_px: float = float("nan")
    detect_pck: float = float("nan")
    detected: float = float("nan")
    points_in_image: int = 0
    detected_visible: float = float("nan")
    points_visible: int = 0


@dataclass(frozen=True)
class EvalResult:
    """Scores per group, frame counts and where things came from (``eval.json``)."""

    stage: str
    gt_source: str
    frames: int
    stage_frames: int
    detect_frames: int
    person_detected: float
    groups: dict[str, GroupScore]
    in_image_only: bool = False
    frame_indices: tuple[int, ...] = ()
    per_frame_mpjpe_mm: dict[str, tuple[float, ...]] | None = None  # per group, NaN: none
    # COCO with several people per image: which annotation was scored in each frame
    person_match: tuple[dict, ...] | None = None

    def to_json(self) -> dict:
        out = asdict(self)
        out["groups"] = {g: asdict(s) for g, s in self.groups.items()}
        return _nan_to_none(out)


def _nan_to_none(obj):
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_nan_to_none(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _clean(a: np.ndarray) -> np.ndarray:
    return np.nan_to_num(np.asarray(a, dtype=np.float64), nan=0.0)


def aligned_3d(
    unit: Unit, pred: np.ndarray, gt: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root-aligned points of ``unit``: pred, gt ``(F, n, 3)`` and the mask ``(F, n)``.

    A frame counts only where the root points are valid in both.
    """
    roots_ok = valid[:, list(unit.root)].all(axis=1)
    cols = list(unit.root) + list(unit.points)
    nr = len(unit.root)
    p = metrics.root_align(_clean(pred[:, cols]), tuple(range(nr)))[:, nr:]
    g = metrics.root_align(_clean(gt[:, cols]), tuple(range(nr)))[:, nr:]
    return p, g, valid[:, list(unit.points)] & roots_ok[:, None]


def root_error(
    unit: Unit, pred: np.ndarray, gt: np.ndarray, valid: np.ndarray
) -> tuple[float, int]:
    """Mean distance (mm) between the predicted and true root positions (camera coordinates,
    no alignment): depth and scale errors show here first. Returns (error, frames)."""
    ok = valid[:, list(unit.root)].all(axis=1)
    p = _clean(pred[:, list(unit.root)]).mean(axis=1, keepdims=True)
    g = _clean(gt[:, list(unit.root)]).mean(axis=1, keepdims=True)
    return metrics.MM * metrics.mean_error(p, g, ok[:, None]), int(ok.sum())


def _weighted(values: list[tuple[float, int]]) -> float:
    """Mean of per-unit values weighted by their counts (NaN when nothing counted)."""
    total = sum(n for v, n in values if n > 0 and np.isfinite(v))
    if total == 0:
        return float("nan")
    return float(sum(v * n for v, n in values if n > 0 and np.isfinite(v)) / total)


def box_size(points_2d: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Longer side of the box of the valid points per frame: ``(F, n, 2)`` -> ``(F,)`` pixels."""
    lo = np.where(valid[..., None], points_2d, np.inf).min(axis=1)
    hi = np.where(valid[..., None], points_2d, -np.inf).max(axis=1)
    span = (hi - lo).max(axis=1)
    return np.where(valid.any(axis=1), span, 0.0)


def _score_2d(
    unit: Unit, pred: np.ndarray, ok: np.ndarray, gt: GroundTruth
) -> tuple[float, float, int]:
    pts = list(unit.points)
    valid = ok[:, pts] & gt.valid_2d[:, pts]
    thr = unit.pck_fraction * box_size(
        gt.points_2d[:, list(unit.box)], gt.valid_2d[:, list(unit.box)]
    )
    p, g = _clean(pred[:, pts]), _clean(gt.points_2d[:, pts])
    n = int(valid.sum())
    return metrics.mean_error(p, g, valid), metrics.pck(p, g, thr, valid), n


def per_frame_mpjpe(names: tuple[str, ...], gt: GroundTruth, pred: Predictions) -> np.ndarray:
    """Root-aligned MPJPE of the units ``names`` per frame: ``(F,)`` mm, NaN where none."""
    valid = gt.valid_3d & pred.valid_3d
    dist, mask = [], []
    for name in names:
        p, g, m = aligned_3d(UNITS[name], pred.points_3d, gt.points_3d, valid)
        dist.append(np.linalg.norm(p - g, axis=-1))
        mask.append(m)
    d, m = np.concatenate(dist, axis=1), np.concatenate(mask, axis=1)
    count = m.sum(axis=1)
    total = np.where(m, d, 0.0).sum(axis=1)
    return np.where(count > 0, metrics.MM * total / np.maximum(count, 1), np.nan)


def score_group(names: tuple[str, ...], gt: GroundTruth, pred: Predictions) -> GroupScore:
    """The :class:`GroupScore` of the units ``names``."""
    mp, pa, acc, jit, jit_gt, root, s2, d2, det = [], [], [], [], [], [], [], [], []
    det_vis: list[tuple[float, int]] = []
    for name in names:
        u = UNITS[name]
        valid = gt.valid_3d & pred.valid_3d
        if gt.has_3d:
            p, g, m = aligned_3d(u, pred.points_3d, gt.points_3d, valid)
            n = int(m.sum())
            mp.append((metrics.MM * metrics.mean_error(p, g, m), n))
            pa_pts = metrics.procrustes_align(
                _clean(pred.points_3d[:, list(u.points)]),
                _clean(gt.points_3d[:, list(u.points)]),
                m,
            )
            pa.append(
                (
                    metrics.MM
                    * metrics.mean_error(pa_pts, _clean(gt.points_3d[:, list(u.points)]), m),
                    n,
                )
            )
            acc.append((metrics.accel_error(p, g, m), n))
            jit.append((metrics.jitter(p, m), n))
            jit_gt.append((metrics.jitter(g, m), n))
            root.append(root_error(u, pred.points_3d, gt.points_3d, valid))
        if gt.has_2d:
            s2.append(_score_2d(u, pred.points_2d, pred.valid_3d, gt))
            d2.append(_score_2d(u, pred.detect_2d, pred.detect_conf >= DETECT_MIN_CONF, gt))
            pts = list(u.points)
            seen = gt.valid_2d[:, pts] & pred.has_detect[:, None]
            found = seen & (pred.detect_conf[:, pts] >= DETECT_MIN_CONF)
            det.append((float(found.sum()) / max(int(seen.sum()), 1), int(seen.sum())))
            if gt.visible is not None:
                vis = gt.visible[:, pts] & pred.has_detect[:, None]
                hit = vis & (pred.detect_conf[:, pts] >= DETECT_MIN_CONF)
                det_vis.append((float(hit.sum()) / max(int(vis.sum()), 1), int(vis.sum())))
    return GroupScore(
        mpjpe_mm=_weighted(mp),
        pa_mpjpe_mm=_weighted(pa),
        accel_error_mm=_weighted(acc),
        jitter_mm=_weighted(jit),
        jitter_gt_mm=_weighted(jit_gt),
        root_error_mm=_weighted(root),
        points_3d=int(sum(n for _, n in mp)),
        error_2d_px=_weighted([(e, n) for e, _, n in s2]),
        pck=_weighted([(c, n) for _, c, n in s2]),
        points_2d=int(sum(n for _, _, n in s2)),
        detect_error_px=_weighted([(e, n) for e, _, n in d2]),
        detect_pck=_weighted([(c, n) for _, c, n in d2]),
        detected=_weighted(det),
        points_in_image=int(sum(n for _, n in det)),
        detected_visible=_weighted(det_vis),
        points_visible=int(sum(n for _, n in det_vis)),
    )


def evaluate(
    gt: GroundTruth,
    pred: Predictions,
    in_image_only: bool = False,
    people: list | None = None,
) -> EvalResult:
    """Score ``pred`` (read for ``gt.frames``) against ``gt``.

    ``in_image_only``: score 3D points only where the ground truth's 2D point lies in the
    image (for upper-body framings, whose legs no camera saw); needs 2D ground truth.
    ``people``: every annotated person per frame (``matching.People``, COCO-WholeBody): the
    one whose box overlaps the captured person's most is scored (:mod:`.matching`).
    A truth in the detector's definitions (``gt.keypoint_defs``) is scored against the
    points fit compared with the detections (``Predictions.as_compared``).
    """
    if gt.keypoint_defs == "detector":
        pred = pred.as_compared()
    matches = None
    if people is not None:
        from monocap.evaluate.matching import captured_boxes, match_people

        boxes = captured_boxes(pred.points_2d, pred.valid_3d, pred.detect_2d, pred.detect_conf)
        gt, found = match_people(gt, people, boxes)
        matches = tuple(asdict(m) for m in found)
    if in_image_only and gt.has_2d:
        gt = dataclasses.replace(gt, valid_3d=gt.valid_3d & gt.valid_2d)
    seen = gt.valid_2d.any(axis=1) if gt.has_2d else gt.valid_3d.any(axis=1)
    person = (pred.presence > 0.5) & seen
    groups = {g: score_group(units, gt, pred) for g, units in GROUPS.items()}
    return EvalResult(
        stage=pred.stage,
        gt_source=gt.source,
        frames=int(len(gt.frames)),
        stage_frames=int(pred.has_stage.sum()),
        detect_frames=int(pred.has_detect.sum()),
        person_detected=float(person.sum() / max(int(seen.sum()), 1)),
        groups=groups,
        in_image_only=bool(in_image_only and gt.has_2d),
        frame_indices=tuple(int(f) for f in gt.frames),
        per_frame_mpjpe_mm={
            g: tuple(float(v) for v in per_frame_mpjpe(units, gt, pred))
            for g, units in GROUPS.items()
        }
        if gt.has_3d
        else None,
        person_match=matches,
    )


def _fmt(v: float, digits: int = 1, percent: bool = False) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{100 * v:.{digits}f}%" if percent else f"{v:.{digits}f}"


TABLE_HEADER = (
    "group",
    "MPJPE mm",
    "PA-MPJPE mm",
    "root mm",
    "accel mm/f²",
    "jitter (gt) mm/f²",
    "2D px",
    "PCK",
    "detect 2D px",
    "detect PCK",
    "detected (visible)",
)


def table_rows(result: EvalResult) -> list[tuple[str, ...]]:
    """One row per group, formatted for :data:`TABLE_HEADER`."""
    rows = []
    for g, s in result.groups.items():
        rows.append(
            (
                g,
                _fmt(s.mpjpe_mm),
                _fmt(s.pa_mpjpe_mm),
                _fmt(s.root_error_mm, 0),
                _fmt(s.accel_error_mm, 2),
                f"{_fmt(s.jitter_mm, 2)} ({_fmt(s.jitter_gt_mm, 2)})",
                _fmt(s.error_2d_px),
                _fmt(s.pck, 0, True),
                _fmt(s.detect_error_px),
                _fmt(s.detect_pck, 0, True),
                f"{_fmt(s.detected, 0, True)} ({_fmt(s.detected_visible, 0, True)})",
            )
        )
    return rows


def markdown_table(result: EvalResult) -> list[str]:
    """The scores as Markdown table lines (the CLI prints these)."""
    lines = ["| " + " | ".join(TABLE_HEADER) + " |", "|" + "---|" * len(TABLE_HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(result)]
    lines.append(
        f"\n{result.stage}: {result.stage_frames}/{result.frames} frames, detect "
        f"{result.detect_frames}/{result.frames}, person found in "
        f"{_fmt(result.person_detected, 0, True)} (ground truth: {result.gt_source}"
        + ("; 3D: in-image points only)" if result.in_image_only else ")")
    )
    for m in result.person_match or ():
        if m["people"] > 1:
            lines.append(
                f"frame {m['frame']}: annotation {m['annotation_id']} of {m['people']} people "
                f"(box overlap {_fmt(m['iou'], 2)})"
            )
    return lines
