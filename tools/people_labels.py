"""Body labels of Pose2Sim's two-person views, each view's from the other three views.

Usage::

    python tools/people_labels.py WORKS [--data DIR] [--out-dir tools/data] [--every 10]

``WORKS/camNN`` are work directories of ``monocap detect camNN.mp4 --max-people 0`` on the
four views of ``pose2sim-multi``. For each view the labelled people of
``tests/data/identity/pose2sim-multi-camNN.json`` are given their tracks (the track their
box overlaps on the nearest hand-labelled frame). Then, as docs/eval.md's multi-view pseudo
ground truth does (``tools/acc_pose2sim.py``): the views' frame offsets and the
calibration's reading are found by triangulation consistency over both people. The labels
of view V are the body keypoints triangulated from the **other three views alone**
(confidence-weighted DLT with view rejection, ``monocap.evaluate.multiview``) and
projected into V, so no label contains view V's own detections. A keypoint is flagged
hidden (COCO flag 1) when it lies on the other person's projected body (capsules,
``monocap.track.visibility``) and that person is nearer the camera; a keypoint that did not
triangulate or falls outside the image is left unlabelled. The labels were drawn alone
over frames of every view and looked at; a person whose labels are visibly off in a view
is left out there (``EXCLUDED``, with the reason, also written into the file's ``info``).

Writes ``pose2sim_multi_camNN_coco.json`` (COCO-WholeBody, 17 body keypoints; one image per
video frame, ``NNNNNN.png``, so frame i is image i; annotations on every ``--every``-th
frame, each with ``person``, the scene's person of the identity labels, and its
triangulation's mean reprojection error ``reprojection_px`` in the three views).
``tools/people_eval.py WORK LABELS`` scores a capture of that view against them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from acc_pose2sim import VIEWS, pseudo_ground_truth
from identity_eval import read_tracks

from monocap.detect.people import persons
from monocap.errors import MonocapError
from monocap.evaluate import multiview as mv
from monocap.evaluate.groundtruth import COCO_BODY_TO_STANDARD
from monocap.io.workdir import WorkDir
from monocap.skeleton import BODY_KEYPOINTS
from monocap.track.identity import load_labels, match_frame
from monocap.track.visibility import LIMB_RADIUS, keypoint_box, segments

REPO = Path(__file__).resolve().parents[1]
PEOPLE = (1, 2)
K = len(BODY_KEYPOINTS)
COCO_ROWS = [BODY_KEYPOINTS.index(n) for n in COCO_BODY_TO_STANDARD]
MIN_POINTS = 8  # an annotation needs this many labelled body keypoints (of 17)
# (view, person) left unlabelled, with why: found by drawing the labels alone over frames
# 10, 40, 70, 90 of each view and looking (not by comparing them with any detection).
EXCLUDED = {
    ("cam01", 2): "the other three views' triangulation of the woman, nearest cam01 and at "
    "its image's lower edge, projects 60-110 px off her body there (her feet below the "
    "image, her head beside it), while it fits her in the other views: cam01's calibration "
    "does not hold that near its lens's edge; the man in cam01 is labelled",
    ("cam03", 2): "the other three views' triangulation of the woman, near cam03's image's "
    "left edge, projects 30-50 px left of her body there (median 39-57 px from the labels by "
    "hand of frames 10, 50 and 90, pose2sim_multi_cam03_woman_hand_coco.json, about the PCK "
    "threshold); the man in cam03 is labelled",
}


def person_tracks(work: Path, labels_path: Path, n: int) -> dict[int, list[int | None]]:
    """``{person: [track id of frame f, or None]}``: the track matched to each labelled
    person on the nearest hand-labelled frame (ties: the earlier)."""
    labels = load_labels(labels_path)
    frames = sorted(labels.boxes)
    tracks = read_tracks(work, frames)
    matched = {f: match_frame(labels.boxes[f], tracks.get(f, {}), 0.3) for f in frames}
    out: dict[int, list[int | None]] = {p: [None] * n for p in PEOPLE}
    for f in range(n):
        near = min(frames, key=lambda g: (abs(g - f), g))
        for p in PEOPLE:
            out[p][f] = matched[near].get(p)
    return out


def person_detections(work: Path, tracks: list[int | None]) -> tuple[np.ndarray, np.ndarray]:
    """One person's body keypoints over the frames: ``(F, 18, 2)`` pixels, ``(F, 18)``."""
    wd = WorkDir(work)
    xy = np.full((len(tracks), K, 2), np.nan)
    conf = np.zeros((len(tracks), K))
    for f, tid in enumerate(tracks):
        rec = wd.read_current("detect", f)
        if tid is None or rec is None:
            continue
        for pid, p in persons(rec):
            if pid == tid:
                xy[f] = np.asarray(p["body_xy"], np.float64)
                conf[f] = np.asarray(p["body_conf"], np.float64)
    return xy, conf


def hidden(xy: np.ndarray, depth: np.ndarray, other_xy: np.ndarray, other_depth: np.ndarray):
    """``(18,) bool``: keypoints ``xy (18, 2)`` on the other person's body (its capsules,
    ``LIMB_RADIUS`` of its size wide) where that person is nearer (median depth, metres)."""
    other = {"body_xy": other_xy, "body_conf": np.isfinite(other_xy).all(axis=1).astype(float)}
    box = keypoint_box(other)
    seg = segments(other)
    if box is None or not len(seg) or not np.isfinite(other_depth).any():
        return np.zeros(len(xy), bool)
    if not np.nanmedian(other_depth) < np.nanmedian(depth):
        return np.zeros(len(xy), bool)
    size = max(box[2] - box[0], box[3] - box[1])
    a, b = seg[None, :, 0], seg[None, :, 1]
    ab = b - a
    t = np.einsum("nmk,nmk->nm", xy[:, None] - a, ab) / np.maximum(
        np.einsum("nmk,nmk->nm", ab, ab), 1e-9
    )
    d = np.linalg.norm(xy[:, None] - (a + np.clip(t, 0, 1)[..., None] * ab), axis=2).min(axis=1)
    return np.nan_to_num(d, nan=np.inf) <= LIMB_RADIUS * size


def annotation(aid: int, frame: int, person: int, xy: np.ndarray, flag: np.ndarray, err: float):
    """A COCO-WholeBody annotation of the 17 body keypoints (rows of ``xy (18, 2)``)."""
    kp = []
    for r in COCO_ROWS:
        kp += (
            [round(float(xy[r, 0]), 1), round(float(xy[r, 1]), 1), int(flag[r])]
            if flag[r]
            else [0, 0, 0]
        )
    pts = xy[[r for r in COCO_ROWS if flag[r]]]
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    return {
        "id": aid,
        "image_id": frame,
        "category_id": 1,
        "person": person,
        "bbox": [
            round(float(x0), 1),
            round(float(y0), 1),
            round(float(x1 - x0), 1),
            round(float(y1 - y0), 1),
        ],
        "keypoints": kp,
        "num_keypoints": int(sum(1 for r in COCO_ROWS if flag[r])),
        "reprojection_px": round(err, 1),
    }


def build(works: Path, data: Path, every: int) -> dict[str, dict]:
    """``{view: COCO document}`` of every view."""
    cams = mv.load_cameras(data / "cameras.json")
    n = min(WorkDir(works / v).read_meta().frame_count for v in VIEWS)
    xy = np.full((len(VIEWS), n, 2 * K, 2), np.nan)
    conf = np.zeros((len(VIEWS), n, 2 * K))
    used = {}
    for c, v in enumerate(VIEWS):
        labels = REPO / "tests" / "data" / "identity" / f"pose2sim-multi-{v}.json"
        tracks = person_tracks(works / v, labels, n)
        used[v] = {p: sorted({t for t in tracks[p] if t is not None}) for p in PEOPLE}
        for i, p in enumerate(PEOPLE):
            xy[c, :, i * K : (i + 1) * K], conf[c, :, i * K : (i + 1) * K] = person_detections(
                works / v, tracks[p]
            )
    offsets, _, reading, consistency, chosen, _ = pseudo_ground_truth(cams, xy, conf)
    docs = {}
    for c, v in enumerate(VIEWS):
        others = [o for o in range(len(VIEWS)) if o != c]
        shifted = [mv.shift_frames(xy[o], conf[o], offsets[o]) for o in others]
        tri = mv.triangulate(
            [chosen[o] for o in others],
            np.stack([s[0] for s in shifted]),
            np.stack([s[1] for s in shifted]),
        )
        cam = chosen[c]
        w, h = cam.size
        images = [{"id": f, "file_name": f"{f:06d}.png", "width": w, "height": h} for f in range(n)]
        anns = []
        for f in range(0, n, every):
            inst = f - offsets[c]
            if not 0 <= inst < n:
                continue
            pts = tri.points[inst].reshape(2, K, 3)
            uv = mv.project(cam, pts)
            depth = cam.to_camera(pts)[..., 2]
            err = tri.error_px[inst].reshape(2, K)
            for i, p in enumerate(PEOPLE):
                if (v, p) in EXCLUDED:
                    continue
                ok = np.isfinite(uv[i]).all(axis=1)
                ok &= (
                    (uv[i, :, 0] >= 0) & (uv[i, :, 0] < w) & (uv[i, :, 1] >= 0) & (uv[i, :, 1] < h)
                )
                flag = np.where(ok, 2, 0)
                hide = hidden(uv[i], depth[i], uv[1 - i], depth[1 - i])
                flag[ok & hide] = 1
                if int((flag[COCO_ROWS] > 0).sum()) < MIN_POINTS:
                    continue
                e = float(np.nanmean(err[i][ok])) if ok.any() else float("nan")
                anns.append(annotation(len(anns) + 1, f, p, uv[i], flag, e))
        docs[v] = {
            "info": {
                "description": (
                    f"Pose2Sim two-person demo, view {v} (perfanalytics/pose2sim, BSD-3-Clause, "
                    "(c) 2022 perfanalytics): body keypoints of both people triangulated from "
                    "the other three views' monocap detections and projected into this view "
                    "(tools/people_labels.py; docs/multi.md). Persons: 1 the man on the "
                    "treadmill, 2 the woman beside it (tests/data/identity)."
                ),
                "frame_offsets": dict(zip(VIEWS, [int(o) for o in offsets], strict=True)),
                "reading": reading,
                "consistency_px": round(float(consistency), 2),
                "tracks": {p: used[v][p] for p in PEOPLE},
                "excluded": {str(p): why for (w, p), why in EXCLUDED.items() if w == v},
            },
            "images": images,
            "annotations": anns,
            "categories": [{"id": 1, "name": "person"}],
        }
    return docs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("works", type=Path)
    ap.add_argument("--data", type=Path, default=REPO / ".." / "shared" / "data" / "pose2sim-multi")
    ap.add_argument("--out-dir", type=Path, default=REPO / "tools" / "data")
    ap.add_argument("--every", type=int, default=10)
    a = ap.parse_args(argv)
    try:
        docs = build(a.works, a.data, a.every)
    except MonocapError as err:
        print(f"error: {err}", file=sys.stderr)
        return err.exit_code
    for v, doc in docs.items():
        path = a.out_dir / f"pose2sim_multi_{v}_coco.json"
        path.write_text(json.dumps(doc, indent=None, separators=(",", ":")) + "\n")
        errs = [x["reprojection_px"] for x in doc["annotations"]]
        print(
            f"{path}: {len(doc['annotations'])} annotations, mean reprojection "
            f"{np.nanmean(errs):.1f} px, tracks {doc['info']['tracks']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
