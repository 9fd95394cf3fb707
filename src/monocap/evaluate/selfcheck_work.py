"""``monocap eval WORK`` without ground truth: the figures of :mod:`monocap.evaluate.selfcheck`
for each stage of a work directory (docs/eval.md, "Without ground truth").

Stages scored: ``fit``, ``refine`` and, where the frame rate is known, ``fit+butterworth``
(fit's keypoints through :func:`monocap.refine.baseline.butterworth`, the baseline refine
must beat). Frames are the work directory's selected frames.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from monocap.errors import StageInputMissing
from monocap.evaluate import selfcheck as sc
from monocap.evaluate.predictions import Predictions, load_predictions, project
from monocap.evaluate.score import _nan_to_none
from monocap.io.workdir import WorkDir

STAGES = ("fit", "refine")
FILTERED = "fit+butterworth"
STATUS_FIELDS = ("refine_status", "converged")


@dataclass(frozen=True)
class StageCheck:
    """One stage's figures. Frame counts over the selected frames: ``fitted`` (a result),
    ``failed`` (a ``.failed.json``), ``fallback`` (refine fell back to fit),
    ``not_converged`` (the solver stopped on its evaluation limit). ``reprojection_px``:
    per group median / p90 px of the points the stage compared with the detections (the
    detector's own where the fit used them); ``reprojection_model_px`` the same of the
    model's keypoints; ``accel_mm`` per group mm/frame²; ``bone_std_mm`` per bone;
    ``feet`` skating and penetration; ``ground`` the plane used (normal, offset m)."""

    stage: str
    frames: int
    fitted: int
    failed: int
    fallback: int
    not_converged: int
    reprojection_px: dict[str, sc.Spread]
    reprojection_model_px: dict[str, sc.Spread]
    accel_mm: dict[str, float]
    bone_std_mm: dict[str, float]
    bone_std_median_mm: float
    feet: sc.FootFigures
    ground: dict | None

    def to_json(self) -> dict:
        return _nan_to_none(asdict(self))


def check_arrays(stage: str, pred: Predictions, fps: float, counts: dict[str, int]) -> StageCheck:
    """The figures of one stage's predictions (read for the selected frames)."""
    pts, valid = pred.points_3d, pred.valid_3d
    ground = sc.ground_plane(pts, valid)
    bones = sc.bone_spread(pts, valid)
    finite = [v for v in bones.values() if np.isfinite(v)]
    return StageCheck(
        stage=stage,
        frames=len(pts),
        fitted=int(pred.has_stage.sum()),
        failed=counts.get("failed", 0),
        fallback=counts.get("fallback", 0),
        not_converged=counts.get("not_converged", 0),
        reprojection_px=sc.reprojection(
            pred.compared_or_model_2d, pred.detect_2d, pred.detect_conf, valid
        ),
        reprojection_model_px=sc.reprojection(
            pred.points_2d, pred.detect_2d, pred.detect_conf, valid
        ),
        accel_mm=sc.root_relative_acceleration(pts, valid),
        bone_std_mm=bones,
        bone_std_median_mm=float(np.median(finite)) if finite else float("nan"),
        feet=sc.foot_figures(pts, valid, ground, fps),
        ground=None
        if ground is None
        else {
            "normal": [float(v) for v in ground.normal],
            "offset_m": ground.offset,
            "method": ground.method,
            "points": ground.points,
        },
    )


def status_counts(work: WorkDir, stage: str, frames: list[int]) -> dict[str, int]:
    """Failed, fallback and not-converged frame counts of ``stage`` over ``frames``."""
    out = {"failed": 0, "fallback": 0, "not_converged": 0}
    for f in frames:
        if work.read_failure(stage, f) is not None:
            out["failed"] += 1
        rec = work.read_frame(stage, f, STATUS_FIELDS)
        if rec is None:
            continue
        if str(rec.get("refine_status", "")) == "fallback":
            out["fallback"] += 1
        elif "converged" in rec and not bool(rec["converged"]):
            out["not_converged"] += 1
    return out


def filtered(pred: Predictions, camera: np.ndarray, fps: float) -> Predictions:
    """``pred`` with its 3D keypoints through the Butterworth baseline (zero-phase, 6 Hz),
    reprojected with ``camera (4,)`` fx, fy, cx, cy."""
    from monocap.refine.baseline import butterworth

    pts = np.where(pred.valid_3d[..., None], pred.points_3d, np.nan)
    smooth = butterworth(pts, fps)
    valid = pred.valid_3d & np.isfinite(smooth).all(axis=-1)
    compared = None
    if pred.compared_3d is not None:
        compared = butterworth(np.where(pred.valid_3d[..., None], pred.compared_3d, np.nan), fps)
        valid &= np.isfinite(compared).all(axis=-1)
    return Predictions(
        FILTERED,
        smooth,
        project(smooth, camera),
        valid,
        pred.has_stage,
        pred.detect_2d,
        pred.detect_conf,
        pred.has_detect,
        pred.presence,
        compared,
        None if compared is None else project(compared, camera),
    )


def check_work(work_dir: Path, with_filter: bool = True) -> dict[str, StageCheck]:
    """Every stage of the work directory that has results, by name."""
    work = WorkDir(work_dir)
    meta = work.read_meta()
    frames = meta.selected()
    out: dict[str, StageCheck] = {}
    for stage in STAGES:
        if not work.frame_indices(stage):
            continue
        pred = load_predictions(work_dir, stage, np.asarray(frames))
        counts = status_counts(work, stage, frames)
        out[stage] = check_arrays(stage, pred, meta.fps, counts)
        if stage == "fit" and with_filter and meta.fps > 0 and len(frames) > 1:
            cam = np.array([meta.camera.fx, meta.camera.fy, meta.camera.cx, meta.camera.cy])
            out[FILTERED] = check_arrays(FILTERED, filtered(pred, cam, meta.fps), meta.fps, counts)
    if not out:
        raise StageInputMissing(f"{work_dir} has no fit or refine results; run `monocap fit` first")
    return out


def _f(v: float, digits: int = 1) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def markdown_table(checks: dict[str, StageCheck]) -> list[str]:
    """One row per stage: the headline figures as Markdown table lines."""
    head = (
        "stage",
        "fitted",
        "fallback",
        "body 2D px (p90)",
        "body 2D px, model's points",
        "hands 2D px (p90)",
        "face 2D px (p90)",
        "body accel mm/f²",
        "bone std mm",
        "skate mm/f",
        "penetration mm",
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, c in checks.items():
        r = c.reprojection_px
        cells = [
            name,
            f"{c.fitted}/{c.frames}",
            str(c.fallback),
            f"{_f(r['body'].median)} ({_f(r['body'].p90)})",
            _f(c.reprojection_model_px["body"].median),
            *(f"{_f(r[g].median)} ({_f(r[g].p90)})" for g in ("hands", "face")),
            _f(c.accel_mm["body"], 2),
            _f(c.bone_std_median_mm),
            _f(c.feet.skate_mm_per_frame),
            _f(c.feet.penetration_mm),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
