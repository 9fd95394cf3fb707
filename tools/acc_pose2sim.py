"""The Pose2Sim section of docs/accuracy.md: four calibrated views, triangulated into
pseudo ground truth, against which monocap's capture of each single view is scored.

Steps (docs/eval.md, "Multi-view pseudo ground truth"):

1. ``monocap run camNN.mp4`` on each view with the calibration's intrinsics.
2. The 18 body keypoints detect found in each view are the triangulation's input.
3. The frame offsets between the views are found by triangulation consistency
   (:func:`monocap.evaluate.multiview.sync_offsets`), then the readings the data's README
   leaves open are decided the same way: how cam01/cam02's 1080 px wide videos sit in the
   1088 px calibration, and whether the distortion coefficients are used as they are or
   divided by 64 (Pose2Sim's own reading).
4. Confidence-weighted DLT with view rejection gives body keypoints in the world frame and
   their reprojection error.
5. For each view, the triangulated points are written in that camera's coordinates as a
   joints npz (docs/eval.md) and ``monocap eval`` scores fit and refine against them;
   the Butterworth-filtered fit is scored the same way.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from acc_common import Cache, capture, fmt

from monocap import pipeline
from monocap.evaluate import multiview as mv
from monocap.evaluate.groundtruth import NAMES, SLICES
from monocap.evaluate.predictions import load_predictions
from monocap.evaluate.score import evaluate
from monocap.evaluate.selfcheck_work import filtered
from monocap.io.workdir import WorkDir

VIEWS = ("cam01", "cam02", "cam03", "cam04")
BODY = SLICES["body"]
MAX_OFFSET = 12  # frames (0.2 s at 60 fps)


def body_detections(work: Path) -> tuple[np.ndarray, np.ndarray]:
    """detect's body keypoints of every selected frame: ``(F, 18, 2)`` pixels, ``(F, 18)``."""
    w = WorkDir(work)
    frames = w.read_meta().selected()
    xy = np.full((len(frames), BODY.stop - BODY.start, 2), np.nan)
    conf = np.zeros(xy.shape[:2])
    for i, f in enumerate(frames):
        rec = w.read_frame("detect", f, ("body_xy", "body_conf"))
        if rec is not None and "body_xy" in rec:
            xy[i], conf[i] = rec["body_xy"], np.nan_to_num(rec["body_conf"])
    return xy, conf


def readings(cams: dict[str, mv.CalibratedCamera], calibrated_width: int) -> dict:
    """Every combination of the open readings: ``{label: [camera per view]}``."""
    crops = {v: mv.crop_hypotheses(cams[v], calibrated_width) for v in VIEWS}
    narrow = [v for v in VIEWS if len(crops[v]) > 1]
    out = {}
    for crop in next(iter(crops[v] for v in narrow)) if narrow else ["as-is"]:
        for dist, scale in (("as-is", 1.0), ("/64", 1 / 64)):
            row = []
            for v in VIEWS:
                cam = crops[v].get(crop, crops[v].get("as-is"))
                row.append(dataclasses.replace(cam, dist=cam.dist * scale))
            out[f"crop {crop}, distortion {dist}"] = row
    return out


def pseudo_ground_truth(cams: dict[str, mv.CalibratedCamera], xy: np.ndarray, conf: np.ndarray):
    """Offsets, the chosen reading and the triangulation of ``xy (C, F, 18, 2)``."""
    base = [cams[v] for v in VIEWS]
    offsets, _ = mv.sync_offsets(base, xy, conf, MAX_OFFSET)
    scores = {
        label: mv.consistency_px(row, xy, conf, offsets)
        for label, row in readings(cams, 1088).items()
    }
    best = min(scores, key=scores.get)
    chosen = readings(cams, 1088)[best]
    offsets, consistency = mv.sync_offsets(chosen, xy, conf, MAX_OFFSET)
    shifted = [mv.shift_frames(xy[c], conf[c], offsets[c]) for c in range(len(VIEWS))]
    tri = mv.triangulate(
        chosen, np.stack([s[0] for s in shifted]), np.stack([s[1] for s in shifted])
    )
    return offsets, scores, best, consistency, chosen, tri


def view_ground_truth(path: Path, cam: mv.CalibratedCamera, tri, offset: int, n: int) -> None:
    """The triangulated body in ``cam``'s coordinates as a joints npz of its frames: row f
    of the triangulation is instant f, this view's frame ``f + offset``."""
    frames = np.arange(n) + offset
    keep = (frames >= 0) & (frames < n)
    pts = cam.to_camera(tri.points[keep])
    np.savez(
        path,
        joints=pts,
        names=np.asarray(NAMES[BODY]),
        frames=frames[keep],
        valid=np.isfinite(pts).all(axis=-1),
        keypoint_defs=np.asarray("detector"),  # the detector's points, triangulated
    )


def run(data: Path, root: Path, cache: Cache) -> dict | None:
    """Capture, triangulate and score; None when the data is absent."""
    if not (data / "cameras.json").is_file():
        return None
    cams = mv.load_cameras(data / "cameras.json")
    spec = {"views": VIEWS, "data": cache.files_key([data / f"{v}.mp4" for v in VIEWS])}
    hit = cache.get("pose2sim", "all", spec)
    if hit is not None:
        return hit
    works = {}
    for v in VIEWS:
        work = root / "pose2sim" / v
        intr = root / "pose2sim" / f"{v}.json"
        intr.parent.mkdir(parents=True, exist_ok=True)
        intr.write_text(json.dumps(cams[v].intrinsics))
        capture(data / f"{v}.mp4", work, cache, pipeline.DetectOptions(intrinsics=intr))
        works[v] = work
    det = [body_detections(works[v]) for v in VIEWS]
    n = min(len(d[0]) for d in det)
    xy = np.stack([d[0][:n] for d in det])
    conf = np.stack([d[1][:n] for d in det])
    offsets, scores, best, consistency, chosen, tri = pseudo_ground_truth(cams, xy, conf)
    err = tri.error_px[np.isfinite(tri.error_px)]
    out = {
        "frames": n,
        "offsets": dict(zip(VIEWS, offsets, strict=True)),
        "readings_px": scores,
        "reading": best,
        "consistency_px": consistency,
        "triangulated": float(np.isfinite(tri.points).all(axis=-1).mean()),
        "reprojection_px": {
            "mean": float(err.mean()),
            "median": float(np.median(err)),
            "p90": float(np.percentile(err, 90)),
        },
        "views_used": float(tri.views.sum(axis=-1)[np.isfinite(tri.error_px)].mean()),
        "per_view_reprojection_px": {
            v: float(np.nanmedian(tri.per_view_px[..., c])) for c, v in enumerate(VIEWS)
        },
        "scores": {},
    }
    for c, v in enumerate(VIEWS):
        gt_path = root / "pose2sim" / f"{v}-triangulated.npz"
        view_ground_truth(gt_path, chosen[c], tri, offsets[c], n)
        truth = pipeline.EvalOptions(gt=gt_path, out=works[v] / "eval-triangulated.json")
        refined = pipeline.EvalOptions(
            gt=gt_path, stage="refine", out=works[v] / "eval-triangulated-refine.json"
        )
        scores = {
            "fit": pipeline.evaluate(works[v], truth).scores,
            "refine": pipeline.evaluate(works[v], refined).scores,
        }
        own = pipeline.evaluate(works[v]).scores["stages"]
        scores["fit+butterworth"] = butterworth_scores(works[v], gt_path)
        out["scores"][v] = {
            s: {
                k: r["groups"]["body"][k]
                for k in ("mpjpe_mm", "pa_mpjpe_mm", "accel_error_mm", "jitter_mm", "jitter_gt_mm")
            }
            | {"frames": r["stage_frames"]}
            for s, r in scores.items()
        }
        out["scores"][v]["self"] = own
    cache.put("pose2sim", "all", spec, out)
    return out


def butterworth_scores(work: Path, gt_path: Path) -> dict:
    """fit's keypoints through the Butterworth baseline, scored against ``gt_path``."""
    from monocap.evaluate.groundtruth import load_ground_truth

    truth = load_ground_truth(gt_path)
    meta = WorkDir(work).read_meta()
    pred = load_predictions(work, "fit", truth.frames)
    cam = np.array([meta.camera.fx, meta.camera.fy, meta.camera.cx, meta.camera.cy])
    return evaluate(truth, filtered(pred, cam, meta.fps)).to_json()


def document(r: dict) -> list[str]:
    """The section's Markdown lines."""
    lines = [
        "## Pose2Sim: four calibrated views, triangulated",
        "",
        "`pose2sim-single` (Pose2Sim's single-person demo, BSD-3): one person walking on a "
        f"treadmill, {r['frames']} frames at 60 fps, four calibrated portrait views. "
        "monocap's own body detections of all four views are triangulated "
        "(confidence-weighted DLT, a view dropped while its reprojection error exceeds "
        f"{mv.MAX_ERROR_PX:g} px, docs/eval.md) into pseudo ground truth; each view's "
        "`monocap run` is then scored against it in that camera's frame (the calibration's "
        "extrinsics). The 2D behind the truth is the same detector's, so this measures "
        "monocap's lifting to 3D, not its detector. The truth is the detector's points, so it "
        "is scored against the points fit compared with the detections (the detector's own "
        "points on the fitted model, `compared_keypoints`), not the model's joint centres.",
        "",
        "Frame offsets found by triangulation consistency (frames of each view after cam01's): "
        + ", ".join(f"{v} {o:+d}" for v, o in r["offsets"].items())
        + ". Readings of the calibration tried (median reprojection px): "
        + "; ".join(f"{k}: {fmt(v)}" for k, v in r["readings_px"].items())
        + f"; kept: **{r['reading']}**.",
        "",
        f"Triangulation: {fmt(100 * r['triangulated'], 0)}% of body keypoint-frames "
        f"triangulated from {fmt(r['views_used'], 1)} views on average; reprojection error "
        f"mean {fmt(r['reprojection_px']['mean'])} px, median "
        f"{fmt(r['reprojection_px']['median'])} px, 90th percentile "
        f"{fmt(r['reprojection_px']['p90'])} px (per view, median: "
        + ", ".join(f"{v} {fmt(e)}" for v, e in r["per_view_reprojection_px"].items())
        + ").",
        "",
        "Body MPJPE (mid-hip aligned) / PA-MPJPE in mm, and acceleration error mm/frame², per "
        "single view. The triangulated truth is not smoothed: its own acceleration (truth "
        "jitter, mm/frame²) bounds how small an acceleration error can be here.",
        "",
        "| view | frames | fit | refine | fit + Butterworth | fit accel | refine accel | "
        "Butterworth accel | truth jitter |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v, s in r["scores"].items():
        cells = [
            f"{fmt(s[k]['mpjpe_mm'])} / {fmt(s[k]['pa_mpjpe_mm'])}"
            for k in ("fit", "refine", "fit+butterworth")
        ]
        acc = [fmt(s[k]["accel_error_mm"], 2) for k in ("fit", "refine", "fit+butterworth")]
        truth = fmt(s["fit"].get("jitter_gt_mm"), 2)
        lines.append(f"| {v} | {s['fit']['frames']} | " + " | ".join([*cells, *acc, truth]) + " |")
    return lines
