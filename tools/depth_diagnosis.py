"""Why is a fit too far away? Depth diagnostics on fitted validation sequences.

Reads the folders ``tools/val_sequences.py score`` leaves (``FOLDER/<sequence>/clip/gt.npz``,
``.../work/detect``, ``.../<NAME>/fit``) and prints per sequence (medians over frames) and on
average over the full-body ones::

    python tools/depth_diagnosis.py /work/wt/valset --name scale-base-th

- ``depth``: the fitted mid-hip depth over the true one (with ``--true-height`` fits, the
  error the stature cannot explain);
- ``det2D`` / ``fit2D``: the scale of the detected / the fitted 2D body and foot keypoints
  against the true model keypoints projected with the true camera (least-squares scale
  about their centroids; 1 = same size; keypoints inside the image with detect confidence
  >= 0.2);
- ``xy3D``: the same scale of the fitted 3D keypoints' image-plane coordinates (x, y, metres,
  about the mid-hip) against the truth's; depth ~ xy3D / fit2D;
- ``shoulders``: the fitted / true shoulder width (3D distance of the shoulder keypoints);
- ``|z| fit / gt``: the mean depth component of the unit directions of the 12 limb and
  torso parts (neck -> shoulders, elbows, wrists, neck -> hips, knees, ankles); a fit
  with smaller |z| than the truth is less foreshortened and must stand further back to
  cover the same pixels;
- with ``--cues``, the same |z| of the lifter's and MediaPipe's directions (the POF
  targets) and their mean angle to the truth, degrees; and ``lift_depth``, the mid-hip
  depth at which the lifter's root-relative 3D keypoints, scaled to the truth's size (mean
  length of the 12 parts), best cover the detected 2D (least squares of the linearised
  projection, :func:`depth_from_points`) over the true depth (1: the lifter's 3D keypoints
  are a depth cue free of the fit's bias at a known stature), and ``lift_fit``, the same at
  the fitted body's size over the fitted depth.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from monocap.skeleton import BODY_PARTS

LIMBS = tuple(BODY_PARTS[:12])
BODY_AND_FEET = np.r_[0:18, 60:66]  # rows of gt.npz keypoints (docs/format.md)


def _scale(a: np.ndarray, b: np.ndarray) -> float:
    """The s minimising ||(a - mean a) - s (b - mean b)||^2."""
    a, b = a - a.mean(0), b - b.mean(0)
    return float(np.sum(a * b) / np.sum(b * b))


def _dirs(points: np.ndarray) -> np.ndarray:
    d = np.array([points[c] - points[p] for p, c in LIMBS])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def depth_from_points(points: np.ndarray, uv: np.ndarray, conf: np.ndarray, camera) -> np.ndarray:
    """The translation T (3,) metres that best places root-relative 3D keypoints
    ``points (K, 3)`` on the detections ``uv (K, 2)`` pixels with weights ``conf (K,)``:
    least squares of (X + T)_x - x (X + T)_z and the same in y, x and y the normalised
    rays (the projection multiplied through by depth, linear in T)."""
    fx, fy, cx, cy = camera
    x, y = (uv[:, 0] - cx) / fx, (uv[:, 1] - cy) / fy
    one, zero = np.ones_like(x), np.zeros_like(x)
    a = np.concatenate([np.stack([one, zero, -x], 1), np.stack([zero, one, -y], 1)])
    b = np.concatenate([x * points[:, 2] - points[:, 0], y * points[:, 2] - points[:, 1]])
    w = np.sqrt(np.concatenate([conf, conf]))
    return np.linalg.lstsq(a * w[:, None], b * w, rcond=None)[0]


def uv_safe(uv: np.ndarray) -> np.ndarray:
    return np.nan_to_num(uv, nan=0.0)


def _part_length(points: np.ndarray) -> float:
    return float(np.mean([np.linalg.norm(points[c] - points[p]) for p, c in LIMBS]))


def _cue_dirs(seq: Path, lifter, frame: int, records: dict, image_size) -> tuple:
    from monocap.fit.pof_source import mask_outside, window_inputs

    uv, conf = window_inputs([records.get(frame + o) for o in lifter.offsets])
    conf = mask_outside(uv, conf, image_size)
    cam = records["camera"]
    lifted = lifter.lift(uv, conf, cam)
    mp = np.asarray(records[frame]["body_dir"], np.float64)[:12]
    return lifted, mp


def diagnose(root: Path, name: str, cues: bool) -> dict[str, float] | None:
    """Medians over the frames of one sequence (None: not fitted under ``name``)."""
    fit_dir = root / name / "fit"
    if not fit_dir.is_dir():
        return None
    with np.load(root / "clip" / "gt.npz", allow_pickle=False) as g:
        gt = {k: g[k] for k in ("keypoints", "keypoints_2d", "camera", "image_size")}
    w, h = (int(v) for v in gt["image_size"])
    fx, fy, cx, cy = (float(v) for v in gt["camera"])
    lifter, records = None, {}
    if cues:
        from monocap.fit.pof_source import LIFT_FIELDS, load_lifter

        lifter = load_lifter()
        for p in sorted((root / "work" / "detect").glob("[0-9]*.npz")):
            with np.load(p, allow_pickle=False) as d:
                records[int(p.stem)] = {k: d[k] for k in (*LIFT_FIELDS, "body_dir")}
        records["camera"] = (fx, fy, cx, cy)
    rows = []
    for path in sorted(fit_dir.glob("[0-9]*.npz")):
        f = int(path.stem)
        with np.load(path, allow_pickle=False) as d:
            fitted = d["keypoints"].astype(np.float64)
        with np.load(root / "work" / "detect" / f"{f:06d}.npz", allow_pickle=False) as d:
            uv = np.concatenate([d["body_xy"], d["feet_xy"].reshape(6, 2)]).astype(np.float64)
            conf = np.concatenate([d["body_conf"], d["feet_conf"].reshape(6)]).astype(np.float64)
        p3, g3 = fitted[BODY_AND_FEET], gt["keypoints"][f][BODY_AND_FEET].astype(np.float64)
        g2 = gt["keypoints_2d"][f][BODY_AND_FEET].astype(np.float64)
        inside = (g2[:, 0] >= 0) & (g2[:, 0] < w) & (g2[:, 1] >= 0) & (g2[:, 1] < h)
        use = (conf >= 0.2) & np.isfinite(uv).all(axis=1) & inside
        if use.sum() < 5:
            continue
        p2 = np.stack([fx * p3[:, 0] / p3[:, 2] + cx, fy * p3[:, 1] / p3[:, 2] + cy], axis=1)
        hip_p, hip_g = p3[[8, 11]].mean(0), g3[[8, 11]].mean(0)
        row = {
            "depth": hip_p[2] / hip_g[2],
            "det2D": _scale(uv[use], g2[use]),
            "fit2D": _scale(p2[use], g2[use]),
            "xy3D": _scale(p3[use, :2] - hip_p[:2], g3[use, :2] - hip_g[:2]),
            "shoulders": np.linalg.norm(p3[5] - p3[2]) / np.linalg.norm(g3[5] - g3[2]),
            "z_fit": np.abs(_dirs(p3)[:, 2]).mean(),
            "z_gt": np.abs(_dirs(g3)[:, 2]).mean(),
        }
        if lifter is not None:
            truth = _dirs(g3)
            lifted, mp = _cue_dirs(root, lifter, f, records, (w, h))
            if lifted is not None:
                lk = lifted.keypoints
                cam = (fx, fy, cx, cy)
                c = np.where(use, conf, 0.0)
                for key, size, depth in (("lift_depth", g3, hip_g), ("lift_fit", p3, hip_p)):
                    pts = lk * (_part_length(size) / _part_length(lk))
                    row[key] = depth_from_points(pts, uv_safe(uv), c, cam)[2] / depth[2]
            lifted = None if lifted is None else lifted.directions[:12]
            for key, d in (("lifter", lifted), ("mediapipe", mp)):
                if d is not None:
                    row[f"z_{key}"] = np.abs(d[:, 2]).mean()
                    cos = np.clip(np.sum(d * truth, axis=1), -1, 1)
                    row[f"angle_{key}"] = float(np.degrees(np.arccos(cos)).mean())
        rows.append(row)
    if not rows:
        return None
    return {k: float(np.median([r[k] for r in rows if k in r])) for k in rows[0]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="a val_sequences folder")
    ap.add_argument("--name", required=True, help="the scored configuration's name")
    ap.add_argument("--cues", action="store_true", help="also the lifter's and MediaPipe's")
    args = ap.parse_args(argv)
    roots = sorted(p.parent for p in args.folder.glob("*/done"))
    if not roots:
        raise SystemExit(f"{args.folder}: no prepared sequences")
    full = []
    for root in roots:
        r = diagnose(root, args.name, args.cues)
        if r is None:
            print(f"{root.name}: not fitted under {args.name}", file=sys.stderr)
            continue
        cells = "  ".join(f"{k} {v:.3f}" for k, v in r.items())
        print(f"{root.name:30s} {cells}")
        if "-upper" not in root.name:
            full.append(r)
    if full:
        keys = [k for k in full[0] if all(k in r for r in full)]
        cells = "  ".join(f"{k} {np.mean([r[k] for r in full]):.3f}" for k in keys)
        print(f"{'mean (full body)':30s} {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
