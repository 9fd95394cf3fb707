"""Where the default detector's body and foot keypoints lie on the body model, learned.

The model's keypoints (tools/body_model_keypoints.py) are joint centres and chosen vertices;
the detector (MediaPipe's pose landmarks, mapped to COCO-18 and feet) marks its own points:
its shoulders, neck and hips sit 0.015-0.02 person box lower (docs/fit.md, "Scale"). Fit's 2D
term compares like with like when the model's side of it uses the detector's points. Each
detected keypoint k becomes a fixed convex combination of the model's own keypoint k and
some rest vertices near it (a KeypointGroup: skinned like any model keypoint, with the same
exact Jacobian), learned as SMPLify-style fitters learn a detector-specific joint regressor::

    python tools/detector_keypoints.py learn DIR [DIR ...] [--first N] \
        --out src/monocap/data/detector_keypoints.npz
    python tools/detector_keypoints.py check /work/wt/valset [--file FILE]

``learn`` reads every finished sequence under the DIRs (a ``done`` marker, ``*/clip/gt.npz``
and ``*/work/detect``: tools/lifter_detected.py renders of TRAIN subjects; any other subject is
refused, so validation and test renders never enter; ``--first N``: the first N names of each
DIR, a fixed set while the folder is still being rendered), poses the model at the truth (gt.npz
theta, t, phi: camera coordinates) and solves, per keypoint, weights a >= 0, sum a = 1 over
the basis (the model keypoint, then its candidate vertices) minimising

    sum_frames c (a . e_frame)^2 / box^2 + RIDGE ||a - e_0||^2,

where e_frame is the linearised image error of each basis point (fx X - (u - cx) Z, and the
same in y, divided by the model keypoint's depth: pixels), c the detection's confidence,
box the person's box (fit's reference size), with Huber reweighting (HUBER box) against the
detector's gross errors; frames whose detected left and right are exchanged (closer to the
truth swapped back) are left out. Candidates: rest vertices of the template within RADIUS of
the model keypoint (farthest-point sampled to N_CAND). The result is written with its
provenance (data, commit, command, per-keypoint median errors before and after).

``check`` prints, on any folder of scored renders (the validation set), per keypoint the
median 2D distance (person boxes) between the detections and the truth's model keypoints
and detector keypoints, and the least-squares scale of the detections against each.
"""

from __future__ import annotations

import argparse
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from monocap.body import BodyParams, KeypointGroup, load_body_model, point_set, points_forward
from monocap.body.forward import rest_vertices
from monocap.body.keypoints import vertex_point_set
from monocap.fit import measurements
from monocap.fit.detector_points import GROUPS, load_detector_points, write_detector_points
from monocap.mocap.split import Split, split_of

log = logging.getLogger("detector_keypoints")

REPO = Path(__file__).resolve().parents[1]
RIDGE = 1e-3  # box^2 per unit weight deviation, against the ~1e3 confident rows per keypoint
HUBER = 0.03  # person boxes: beyond this a row's weight falls as 1 / error
N_CAND = 24
# Rest-pose radius of the candidate vertices, metres: head points are close together.
# The hip joints lie 6 cm or more inside the skin, the shoulders 5 cm.
RADIUS = {"nose": 0.03, "R_eye": 0.02, "L_eye": 0.02, "R_ear": 0.03, "L_ear": 0.03}
RADIUS |= {"R_hip": 0.15, "L_hip": 0.15, "R_shoulder": 0.12, "L_shoulder": 0.12, "neck": 0.12}
RADIUS_DEFAULT = 0.08
RADIUS_FOOT = 0.04
# Left/right pairs of the body group (COCO-18 rows) for the swap test.
PAIRS = ((2, 5), (3, 6), (4, 7), (8, 11), (9, 12), (10, 13), (14, 15), (16, 17))


def sequences(dirs: list[Path], first: int | None = None) -> list[Path]:
    """The finished sequences (a ``done`` marker, ``clip/gt.npz`` and detections) of each
    folder in name order; ``first``: only the first that many names of each folder, so that a
    folder still being rendered (in name order) gives the same set later."""
    out = []
    for d in dirs:
        names = sorted(p.parent.parent for p in d.glob("*/clip/gt.npz"))
        for seq in names if first is None else names[:first]:
            if (seq / "done").exists() and any((seq / "work" / "detect").glob("*.npz")):
                out.append(seq)
    return out


def subject_of(gt) -> str:
    motion = str(gt["motion"])
    if not motion.startswith("cmu:"):
        raise SystemExit(f"not a CMU render: {motion}")
    return motion[4:].split("_")[0]


def _frames(seq: Path):
    """Per frame: (params, detected Measurements limited to the image, box px, intrinsics)."""
    with np.load(seq / "clip" / "gt.npz", allow_pickle=False) as z:
        gt = {k: z[k] for k in ("camera", "image_size", "phi", "frames", "theta", "t", "sigma")}
    cam = tuple(float(v) for v in gt["camera"])
    size = tuple(int(v) for v in gt["image_size"])
    phi = np.asarray(gt["phi"], float)
    for row in range(len(gt["frames"])):
        path = seq / "work" / "detect" / f"{row:06d}.npz"
        if not path.exists():
            continue
        with np.load(path, allow_pickle=False) as rec:
            meas = measurements.from_detect(rec)
        meas = measurements.drop_outside_image(meas, size)
        params = BodyParams(
            theta=np.asarray(gt["theta"][row], float),
            t=np.asarray(gt["t"][row], float),
            phi=phi,
            sigma=np.asarray(gt["sigma"][row], float),
        )
        yield params, meas, measurements.box_size(meas, float(size[1])), cam


def _project(p: np.ndarray, cam) -> np.ndarray:
    fx, fy, cx, cy = cam
    z = np.maximum(p[..., 2], 1e-3)
    return np.stack([fx * p[..., 0] / z + cx, fy * p[..., 1] / z + cy], axis=-1)


def _swapped(det: np.ndarray, conf: np.ndarray, truth: np.ndarray) -> bool:
    """Are the detected body keypoints (18, 2) closer to the truth with left and right
    exchanged (the detector's facing-away confusion)?"""
    perm = np.arange(18)
    for a, b in PAIRS:
        perm[a], perm[b] = b, a
    ok = (conf > 0) & (conf[perm] > 0) & np.all(np.isfinite(det), axis=1)
    if ok.sum() < 6:
        return False
    d0 = np.linalg.norm(det[ok] - truth[ok], axis=1).mean()
    d1 = np.linalg.norm(det[perm][ok] - truth[ok], axis=1).mean()
    return bool(d1 < 0.7 * d0)


def candidates(model, canon: KeypointGroup, group: str) -> list[np.ndarray]:
    """Per keypoint of ``group``, rest vertex ids near the model keypoint (farthest-point
    sampled)."""
    verts = rest_vertices(model, np.zeros(model.shape_basis.shape[-1]))
    rest = points_forward(model, BodyParams.zeros(model), point_set(model, [group]))
    out = []
    for k, name in enumerate(canon.names):
        r = RADIUS_FOOT if group.endswith("foot") else RADIUS.get(name, RADIUS_DEFAULT)
        near = np.flatnonzero(np.linalg.norm(verts - rest[k], axis=1) < r)
        chosen: list[int] = []
        if len(near):
            d = np.linalg.norm(verts[near] - rest[k], axis=1)
            chosen = [int(near[np.argmax(d)])]
            dist = np.linalg.norm(verts[near] - verts[chosen[0]], axis=1)
            while len(chosen) < min(N_CAND, len(near)):
                i = int(np.argmax(dist))
                chosen.append(int(near[i]))
                dist = np.minimum(dist, np.linalg.norm(verts[near] - verts[near[i]], axis=1))
        out.append(np.array(sorted(chosen), dtype=np.int64))
    return out


def collect(model, seqs: list[Path], cands: dict[str, list[np.ndarray]]):
    """Per group, per keypoint: rows (M, 2, B) of the linearised basis errors in pixels,
    their confidences (M,) and boxes (M,)."""
    pset = point_set(model, GROUPS)
    sl = _slices(model)
    all_ids = np.unique(np.concatenate([c for g in GROUPS for c in cands[g] if len(c)]))
    vset = vertex_point_set(model, all_ids)
    col = {int(v): i for i, v in enumerate(all_ids)}
    rows = {g: [[] for _ in cands[g]] for g in GROUPS}
    n_frames = n_swapped = 0
    for i, seq in enumerate(seqs):
        if i % 20 == 0:
            log.info("sequence %d of %d", i, len(seqs))
        for params, meas, box, cam in _frames(seq):
            n_frames += 1
            pts = points_forward(model, params, pset)
            canon = {g: pts[sl[g]] for g in GROUPS}
            body = meas.keypoints.get("body")
            if body is None:
                continue
            if _swapped(body.uv, body.conf, _project(canon["body"], cam)):
                n_swapped += 1
                continue
            verts = points_forward(model, params, vset)
            fx, fy, cx, cy = cam
            for g in GROUPS:
                kp = meas.keypoints.get(g)
                if kp is None:
                    continue
                for k, ids in enumerate(cands[g]):
                    c = float(kp.conf[k])
                    if not (c > 0 and np.all(np.isfinite(kp.uv[k]))):
                        continue
                    basis = np.vstack([canon[g][k][None], verts[[col[int(i)] for i in ids]]])
                    u, v = kp.uv[k]
                    z0 = max(float(canon[g][k][2]), 1e-3)
                    e = np.stack(
                        [
                            (fx * basis[:, 0] - (u - cx) * basis[:, 2]) / z0,
                            (fy * basis[:, 1] - (v - cy) * basis[:, 2]) / z0,
                        ]
                    )
                    rows[g][k].append((e, c, box))
    log.info("%d frames, %d left out as left/right swapped", n_frames, n_swapped)
    return rows


def _slices(model) -> dict[str, slice]:
    out, start = {}, 0
    for g in GROUPS:
        n = len(model.keypoints[g].names)
        out[g] = slice(start, start + n)
        start += n
    return out


def solve(rows, n_basis: int) -> tuple[np.ndarray, float, float]:
    """Weights (B,) >= 0 summing to 1, and the median image error (boxes) of the model
    keypoint and of the learned point over the rows."""
    e = np.stack([r[0] for r in rows])  # (M, 2, B)
    c = np.array([r[1] for r in rows])
    box = np.array([r[2] for r in rows])
    e = e / box[:, None, None]
    e0 = np.zeros(n_basis)
    e0[0] = 1.0
    a = e0.copy()
    before = np.median(np.linalg.norm(e[:, :, 0], axis=1))
    for _ in range(8):
        err = np.linalg.norm(e @ a, axis=1)
        huber = np.where(err > HUBER, HUBER / np.maximum(err, 1e-12), 1.0)
        w = np.sqrt(c * huber)
        A = np.vstack(
            [
                (w[:, None, None] * e).reshape(-1, n_basis),
                np.sqrt(RIDGE) * np.eye(n_basis),
                1e3 * np.ones((1, n_basis)),
            ]
        )
        b = np.concatenate([np.zeros(2 * len(e)), np.sqrt(RIDGE) * e0, [1e3]])
        a_new, _ = nnls(A, b, maxiter=50 * n_basis)
        a_new /= a_new.sum()
        if np.max(np.abs(a_new - a)) < 1e-5:
            a = a_new
            break
        a = a_new
    after = np.median(np.linalg.norm(e @ a, axis=1))
    return a, float(before), float(after)


def learned_group(canon: KeypointGroup, ids: list[np.ndarray], weights: list[np.ndarray]):
    """The KeypointGroup of the learned points: a0 x the model keypoint + sum a_i vertex_i."""
    vk, vi, vw, jk, ji, jw = [], [], [], [], [], []
    for k in range(len(canon.names)):
        a = weights[k]
        m = canon.vertex_kp == k
        vk += [k] * int(m.sum())
        vi += list(canon.vertex_index[m])
        vw += list(a[0] * canon.vertex_weight[m])
        m = canon.joint_kp == k
        jk += [k] * int(m.sum())
        ji += list(canon.joint_index[m])
        jw += list(a[0] * canon.joint_weight[m])
        keep = a[1:] > 1e-4
        vk += [k] * int(keep.sum())
        vi += list(ids[k][keep])
        vw += list(a[1:][keep])
    return KeypointGroup(
        names=canon.names,
        vertex_kp=np.array(vk, np.int64),
        vertex_index=np.array(vi, np.int64),
        vertex_weight=np.array(vw, float),
        joint_kp=np.array(jk, np.int64),
        joint_index=np.array(ji, np.int64),
        joint_weight=np.array(jw, float),
    )


def learn(args) -> int:
    model = load_body_model()
    seqs = sequences(args.dirs, args.first)
    for seq in seqs:
        with np.load(seq / "clip" / "gt.npz", allow_pickle=False) as gt:
            subj = subject_of(gt)
        if split_of(subj) is not Split.TRAIN:
            raise SystemExit(f"{seq}: subject {subj} is not a TRAIN subject")
    if not seqs:
        raise SystemExit("no finished sequence (*/clip/gt.npz with work/detect) found")
    log.info("%d sequences of TRAIN subjects", len(seqs))
    cands = {g: candidates(model, model.keypoints[g], g) for g in GROUPS}
    rows = collect(model, seqs, cands)
    groups, stats = {}, {}
    for g in GROUPS:
        weights = []
        for k, name in enumerate(model.keypoints[g].names):
            n_b = 1 + len(cands[g][k])
            if len(rows[g][k]) < 50:
                log.warning("%s/%s: %d rows, kept as the model's", g, name, len(rows[g][k]))
                a = np.zeros(n_b)
                a[0] = 1.0
                weights.append(a)
                continue
            a, before, after = solve(rows[g][k], n_b)
            weights.append(a)
            stats[f"{g}/{name}"] = {
                "rows": len(rows[g][k]),
                "median_before_box": round(before, 4),
                "median_after_box": round(after, 4),
                "model_weight": round(float(a[0]), 3),
            }
            log.info("%s/%s: %.4f -> %.4f box (a0 %.2f)", g, name, before, after, a[0])
        groups[g] = learned_group(model.keypoints[g], cands[g], weights)
    commit = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    provenance = {
        "tool": "tools/detector_keypoints.py learn",
        "command": " ".join(["python", "tools/detector_keypoints.py", *sys.argv[1:]]),
        "commit": commit,
        "data": f"{len(seqs)} monocap synth renders of CMU clips of TRAIN subjects, "
        "detected by the default detector (tools/lifter_detected.py)",
        "ridge": RIDGE,
        "huber_box": HUBER,
        "candidates": N_CAND,
        "sequences": [seq.name for seq in seqs],
        "keypoints": stats,
    }
    write_detector_points(args.out, model, groups, provenance)
    log.info("wrote %s", args.out)
    return 0


def check(args) -> int:
    model = load_body_model()
    from monocap.fit.model import KeypointModel

    km = KeypointModel(model, detector=load_detector_points(model, args.file))
    fixed = km.layout((), translation=False)
    errs = {"model": {}, "detector": {}}
    scales = {"model": [], "detector": []}
    for seq in sequences([args.folder]):
        for params, meas, box, cam in _frames(seq):
            body = meas.keypoints.get("body")
            if body is None:
                continue
            uv = _project(km.evaluate(params, fixed).points, cam)
            pred = {
                "model": {g: uv[km.slices[g]] for g in GROUPS},
                "detector": {g: uv[km.slices_2d[g]] for g in GROUPS},
            }
            if _swapped(body.uv, body.conf, pred["model"]["body"]):
                continue
            for which, p in pred.items():
                det_all, tru_all = [], []
                for g in GROUPS:
                    kp = meas.keypoints.get(g)
                    if kp is None:
                        continue
                    ok = (kp.conf >= 0.2) & np.all(np.isfinite(kp.uv), axis=1)
                    for k in np.flatnonzero(ok):
                        key = f"{g}/{model.keypoints[g].names[k]}"
                        d = np.linalg.norm(kp.uv[k] - p[g][k]) / box
                        errs[which].setdefault(key, []).append(d)
                    det_all.append(kp.uv[ok])
                    tru_all.append(p[g][ok])
                det, tru = np.vstack(det_all), np.vstack(tru_all)
                if len(det) >= 6:
                    dc, tc = det - det.mean(0), tru - tru.mean(0)
                    scales[which].append(float(np.sum(dc * tc) / np.sum(tc * tc)))
    print("| keypoint | model | detector points |")
    print("|---|---|---|")
    for key in errs["model"]:
        a = np.median(errs["model"][key])
        b = np.median(errs["detector"][key])
        print(f"| {key} | {a:.4f} | {b:.4f} |")
    all_a = np.concatenate([np.asarray(v) for v in errs["model"].values()])
    all_b = np.concatenate([np.asarray(v) for v in errs["detector"].values()])
    print(f"| all (median, box) | {np.median(all_a):.4f} | {np.median(all_b):.4f} |")
    print(f"| all (mean, box) | {np.mean(all_a):.4f} | {np.mean(all_b):.4f} |")
    print(
        f"| detected / predicted scale (median over frames) | "
        f"{np.median(scales['model']):.4f} | {np.median(scales['detector']):.4f} |"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("learn")
    p.add_argument("dirs", nargs="+", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--first", type=int, default=None, help="the first N sequences of each DIR")
    p = sub.add_parser("check")
    p.add_argument("folder", type=Path)
    p.add_argument("--file", type=Path, default=None)
    args = ap.parse_args(argv)
    return learn(args) if args.cmd == "learn" else check(args)


if __name__ == "__main__":
    sys.exit(main())
