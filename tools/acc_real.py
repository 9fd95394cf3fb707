"""Real footage for tools/accuracy.py: the figures that need no ground truth
(``monocap eval WORK``) on real clips, and 2D scores on a hand-labelled photo with two
people (COCO-WholeBody format, ``tools/data/sports2d_frame120_coco.json``).

Clips: ``pose2sim-single/cam03.mp4`` (treadmill walking, 1088x1920, 60 fps, its calibrated
intrinsics) and ``sports2d-demo/demo.mp4`` (outdoors, several people, 1768x994, 30 fps,
the default camera).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
from acc_common import REPO, Cache, capture, fmt

from monocap import pipeline

COCO_FILE = REPO / "tools" / "data" / "sports2d_frame120_coco.json"
STAGES = ("fit", "refine", "fit+butterworth")


def clips(shared: Path, root: Path) -> dict[str, tuple[Path, pipeline.DetectOptions, Path]]:
    """``{name: (video, detect options, work directory)}`` of the clips present."""
    out = {}
    p2s = shared / "pose2sim-single" / "cam03.mp4"
    if p2s.is_file():
        from monocap.evaluate.multiview import load_cameras

        cam = load_cameras(shared / "pose2sim-single" / "cameras.json")["cam03"]
        intr = root / "pose2sim" / "cam03.json"
        intr.parent.mkdir(parents=True, exist_ok=True)
        intr.write_text(json.dumps(cam.intrinsics))
        # the same work directory as the Pose2Sim section's view: captured once
        options = pipeline.DetectOptions(intrinsics=intr)
        out["pose2sim-cam03"] = (p2s, options, root / "pose2sim" / "cam03")
    demo = shared / "sports2d-demo" / "demo.mp4"
    if demo.is_file():
        out["sports2d-demo"] = (demo, pipeline.DetectOptions(), root / "real" / "sports2d-demo")
    return out


def run_clips(shared: Path, root: Path, cache: Cache) -> dict:
    """No-ground-truth figures per clip and stage."""
    results = {}
    for name, (video, options, work) in clips(shared, root).items():
        capture(video, work, cache, options)
        results[name] = pipeline.evaluate(work).scores["stages"]
    return results


def run_coco(shared: Path, root: Path, cache: Cache) -> dict | None:
    """Capture the labelled frame as a photo and score it against the labels."""
    demo = shared / "sports2d-demo" / "demo.mp4"
    if not demo.is_file():
        return None
    meta = json.loads(COCO_FILE.read_text())
    folder = root / "coco" / "frames"
    folder.mkdir(parents=True, exist_ok=True)
    image = folder / meta["images"][0]["file_name"]
    if not image.is_file():
        cap = cv2.VideoCapture(str(demo))
        cap.set(cv2.CAP_PROP_POS_FRAMES, meta["info"]["source_frame"])
        ok, frame = cap.read()
        cap.release()
        if not ok:
            return None
        cv2.imwrite(str(image), frame)
    work = root / "coco" / "work"
    capture(folder, work, cache, refine=False)
    return pipeline.evaluate(work, pipeline.EvalOptions(gt=COCO_FILE)).scores


def document_clips(clips_result: dict) -> list[str]:
    """The real clips' Markdown lines."""
    lines = [
        "## Real footage, no ground truth",
        "",
        "`monocap eval WORK` without `--gt` (docs/eval.md): 2D distance to the detections "
        "of the points fit compared with them (for the body and feet the default detector's "
        "own points on the fitted model; median, 90th percentile in brackets), the same of "
        "the model's own body keypoints (whose joint centres the detector does not mark: "
        "its shoulders and hips sit elsewhere, docs/fit.md), acceleration "
        "of root-relative body keypoints, spread of bone lengths (median over 10 bones of "
        "each bone's standard deviation), foot skating (horizontal speed of the lowest "
        "foot while it touches the ground) and penetration below the sequence's ground. "
        "On the treadmill the standing foot moves with the belt, which reads as skating.",
        "",
        "| clip | stage | fitted | fallback | body 2D px | body 2D px, model's points | "
        "hands 2D px | face 2D px | body accel mm/f² | bone std mm | skate mm/frame | "
        "penetration mm |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for clip, stages in clips_result.items():
        for stage in STAGES:
            s = stages.get(stage)
            if s is None:
                continue
            r = s["reprojection_px"]
            px = [f"{fmt(r[g]['median'])} ({fmt(r[g]['p90'])})" for g in ("body", "hands", "face")]
            model = s.get("reprojection_model_px", {}).get("body", {}).get("median")
            px.insert(1, fmt(model))
            lines.append(
                f"| {clip} | {stage} | {s['fitted']}/{s['frames']} | {s['fallback']} | "
                + " | ".join(px)
                + f" | {fmt(s['accel_mm']['body'], 2)} | {fmt(s['bone_std_median_mm'])} | "
                f"{fmt(s['feet']['skate_mm_per_frame'])} | {fmt(s['feet']['penetration_mm'])} |"
            )
    return lines


def document_coco(coco: dict) -> list[str]:
    """The labelled photo's Markdown lines."""
    m = (coco.get("person_match") or [{}])[0]
    b = coco["groups"]["body"]
    return [
        "## A photo with two people (COCO-WholeBody format)",
        "",
        "Frame 120 of the Sports2D demo, its two people's 17 body keypoints labelled by "
        "hand (`tools/data/sports2d_frame120_coco.json`, about 10 px precision), captured "
        "as a photo (`monocap run` on the frame, no refine) and scored by `monocap eval "
        "--gt`: the annotation scored is the one whose box overlaps the captured "
        f"person's most: annotation {m.get('annotation_id')} of {m.get('people')} "
        f"(box overlap {fmt(m.get('iou'), 2)}).",
        "",
        "| body 2D px (fit) | body PCK@0.1 (fit) | detect 2D px | detect PCK | detected |",
        "|---|---|---|---|---|",
        f"| {fmt(b['error_2d_px'])} | {fmt(b['pck'], percent=True)} | "
        f"{fmt(b['detect_error_px'])} | {fmt(b['detect_pck'], percent=True)} | "
        f"{fmt(b['detected'], percent=True)} |",
    ]
