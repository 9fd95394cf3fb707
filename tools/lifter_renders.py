"""The lifter and the detector on ``monocap synth`` renders with real detections (docs/lifter.md).

For folders prepared by ``tools/val_sequences.py prepare`` (``LABEL/clip`` with gt.npz and
``LABEL/work`` with detect/), measures per sequence, against the exact ground truth:

* the detector's 2D error (median and 90th percentile, in units of the person's box) and its
  left/right confusions: frames whose detected shoulders and hips lie on the other side of
  each other than the truth's (both pairs at least 0.05 box apart in the truth);
* keypoints outside the image: their mean confidence and median error (the detector
  extrapolates them);
* the mean angle (degrees) between the true part directions and the lifter's, on the
  detections the way fit feeds it (keypoints outside the image masked,
  :func:`monocap.fit.pof_source.mask_outside`) and on the exact 2D, and MediaPipe's
  (detect's ``body_dir``); per part over the full-body sequences.

Usage: ``python tools/lifter_renders.py /work/wt/valset [--model FILE] [--out FILE.json]``.
Only renders of VALIDATION subjects may steer choices (tools/val_sequences.py makes those).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from monocap.fit.pof_source import mask_outside
from monocap.lift import Lifter
from monocap.lift import normalise as nz

N = nz.KEYPOINT_NAMES.index
PART_NAMES = [f"{nz.KEYPOINT_NAMES[a]}>{nz.KEYPOINT_NAMES[b]}" for a, b in nz.PARTS]


def load(root: Path) -> dict[str, np.ndarray]:
    """Truth and detections of one prepared sequence (K = the lifter's 24 keypoints)."""
    with np.load(root / "clip" / "gt.npz", allow_pickle=False) as gt:
        names = [str(n) for n in gt["keypoint_names"]]
        want = [f"body/{n}" for n in nz.KEYPOINT_NAMES[:18]] + [
            f"{s}_foot/{n[2:]}" for s, n in zip("LLLRRR", nz.KEYPOINT_NAMES[18:], strict=True)
        ]
        idx = [names.index(n) for n in want]
        frames = gt["frames"].astype(np.int64)
        out = {
            "true_uv": gt["keypoints_2d"][:, idx].astype(np.float64),
            "true_3d": gt["keypoints"][:, idx].astype(np.float64),
            "in_image": gt["in_image"][:, idx].astype(bool),
            "camera": gt["camera"].astype(np.float64),
            "size": tuple(int(v) for v in gt["image_size"]),
        }
    f = len(frames)
    uv = np.full((f, nz.N_KEYPOINTS, 2), np.nan)
    conf = np.zeros((f, nz.N_KEYPOINTS))
    mp = np.full((f, nz.N_PARTS, 3), np.nan)
    for r, frame in enumerate(frames):
        path = root / "work" / "detect" / f"{int(frame):06d}.npz"
        if not path.is_file():
            continue
        with np.load(path, allow_pickle=False) as d:
            if "body_xy" not in d:
                continue
            uv[r], conf[r] = nz.stack_keypoints(
                d["body_xy"], d["body_conf"], d["feet_xy"], d["feet_conf"]
            )
            if "body_dir" in d:
                mp[r] = np.where((d["body_dir_conf"] > 0)[:, None], d["body_dir"], np.nan)
    return {**out, "det_uv": uv, "det_conf": conf, "mp_dirs": mp}


def lift_sequence(
    lifter: Lifter, uv: np.ndarray, conf: np.ndarray, camera
) -> tuple[np.ndarray, np.ndarray]:
    """The lifter's directions ``(F, P, 3)`` and root-relative keypoints ``(F, K, 3)``
    metres, camera axes (NaN where it gives none), windows as fit's."""
    f = len(uv)
    out = np.full((f, nz.N_PARTS, 3), np.nan)
    kps = np.full((f, nz.N_KEYPOINTS, 3), np.nan)
    for i in range(f):
        idx = i + lifter.offsets
        ok = (idx >= 0) & (idx < f)
        wu = np.full((lifter.window, nz.N_KEYPOINTS, 2), np.nan)
        wc = np.zeros((lifter.window, nz.N_KEYPOINTS))
        wu[ok], wc[ok] = uv[idx[ok]], conf[idx[ok]]
        lifted = lifter.lift(wu, wc, tuple(camera))
        if lifted is not None:
            out[i], kps[i] = lifted.directions, lifted.keypoints
    return out, kps


def mpjpe_mm(kps: np.ndarray, true_3d: np.ndarray) -> float:
    """Mean distance (mm) of root-relative keypoints ``(F, K, 3)`` from the truth's (the
    mid-hip point subtracted), over the frames lifted."""
    hips = [N("R_hip"), N("L_hip")]
    rel = true_3d - true_3d[:, hips].mean(axis=1, keepdims=True)
    return 1000.0 * float(np.nanmean(np.linalg.norm(kps - rel, axis=-1)))


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Degrees between unit vectors ``(..., 3)`` (NaN where either is NaN)."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def swapped_frames(true_uv: np.ndarray, det_uv: np.ndarray, box: np.ndarray) -> np.ndarray:
    """``(F,) bool``: shoulders and hips both detected on the wrong sides (see docstring)."""
    out = np.ones(len(true_uv), dtype=bool)
    for right, left in (("R_shoulder", "L_shoulder"), ("R_hip", "L_hip")):
        t = true_uv[:, N(left), 0] - true_uv[:, N(right), 0]
        d = det_uv[:, N(left), 0] - det_uv[:, N(right), 0]
        out &= (np.abs(t) > 0.05 * box) & (np.sign(t) != np.sign(d))
    return out


def measure(root: Path, lifter: Lifter) -> dict:
    s = load(root)
    t_uv = s["true_uv"]
    lo, hi = np.nanmin(t_uv[:, :18], axis=1), np.nanmax(t_uv[:, :18], axis=1)
    box = (hi - lo).max(axis=1)
    seen = (s["det_conf"] >= nz.MIN_CONF) & np.isfinite(s["det_uv"]).all(axis=-1)
    err = np.linalg.norm(s["det_uv"] - t_uv, axis=-1) / box[:, None]
    swap = swapped_frames(t_uv, s["det_uv"], box)
    good = seen & s["in_image"] & ~swap[:, None]
    outside = seen & ~s["in_image"]
    true_dirs = nz.part_directions(s["true_3d"])
    conf = mask_outside(s["det_uv"], s["det_conf"], s["size"])
    lifted, kp_l = lift_sequence(lifter, s["det_uv"], conf, s["camera"])
    exact_conf = s["in_image"].astype(np.float64)
    exact_conf[:, [N("L_small_toe"), N("R_small_toe")]] = 0.0  # the detector has none
    exact, kp_e = lift_sequence(lifter, t_uv, exact_conf, s["camera"])
    a_l, a_e, a_m = (angles(d, true_dirs) for d in (lifted, exact, s["mp_dirs"]))
    return {
        "in_image_body": round(float(s["in_image"][:, :18].mean()), 2),
        "error_median_box": round(float(np.median(err[good])), 4),
        "error_p90_box": round(float(np.quantile(err[good], 0.9)), 4),
        "swapped_frames": int(swap.sum()),
        "frames": int(len(swap)),
        "swap_pattern": "".join("x" if v else "." for v in swap),
        "outside_seen": int(outside.sum()),
        "outside_conf_mean": round(float(s["det_conf"][outside].mean()), 2)
        if outside.any()
        else None,
        "outside_error_median_box": round(float(np.median(err[outside])), 3)
        if outside.any()
        else None,
        "lifter_deg": round(float(np.nanmean(a_l)), 1),
        "lifter_exact_2d_deg": round(float(np.nanmean(a_e)), 1),
        "mediapipe_deg": round(float(np.nanmean(a_m)), 1),
        "lifter_mpjpe_mm": round(mpjpe_mm(kp_l, s["true_3d"]), 1),
        "lifter_exact_2d_mpjpe_mm": round(mpjpe_mm(kp_e, s["true_3d"]), 1),
        "per_part": {
            "lifter": [round(float(v), 1) for v in np.nanmean(a_l, axis=0)],
            "lifter_exact_2d": [round(float(v), 1) for v in np.nanmean(a_e, axis=0)],
            "mediapipe": [round(float(v), 1) for v in np.nanmean(a_m, axis=0)],
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="prepared by tools/val_sequences.py prepare")
    ap.add_argument("--model", type=Path, default=None, help="default: the shipped network")
    ap.add_argument("--out", type=Path, default=None, help="also write the numbers as JSON")
    args = ap.parse_args(argv)
    lifter = Lifter(args.model)
    roots = sorted(p.parent for p in args.folder.glob("*/done"))
    if not roots:
        raise SystemExit(f"{args.folder}: no prepared sequences")
    result = {"model": str(lifter.path), "sequences": {r.name: measure(r, lifter) for r in roots}}
    full = [v for k, v in result["sequences"].items() if "upper" not in k]
    result["full_body_per_part"] = {
        src: dict(
            zip(
                PART_NAMES,
                np.round(np.mean([v["per_part"][src] for v in full], axis=0), 1),
                strict=True,
            )
        )
        for src in ("lifter", "lifter_exact_2d", "mediapipe")
    }
    seqs = list(result["sequences"].values())
    for key in ("lifter_deg", "lifter_exact_2d_deg", "mediapipe_deg", "lifter_mpjpe_mm",
                "lifter_exact_2d_mpjpe_mm"):  # fmt: skip
        result[f"mean_{key}"] = round(float(np.mean([v[key] for v in seqs])), 1)
    print("| sequence | 2D error median / p90 (box) | swapped frames | outside: seen, conf, "
          "error | lifter | lifter, exact 2D | MediaPipe (degrees) | lifter MPJPE, detections "
          "/ exact 2D (mm) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for name, v in result["sequences"].items():
        print(
            f"| {name} | {v['error_median_box']:.3f} / {v['error_p90_box']:.3f} | "
            f"{v['swapped_frames']}/{v['frames']} | {v['outside_seen']}, "
            f"{v['outside_conf_mean']}, {v['outside_error_median_box']} | {v['lifter_deg']} | "
            f"{v['lifter_exact_2d_deg']} | {v['mediapipe_deg']} | {v['lifter_mpjpe_mm']} / "
            f"{v['lifter_exact_2d_mpjpe_mm']} |"
        )
    print(
        f"| mean | | | | {result['mean_lifter_deg']} | {result['mean_lifter_exact_2d_deg']} | "
        f"{result['mean_mediapipe_deg']} | {result['mean_lifter_mpjpe_mm']} / "
        f"{result['mean_lifter_exact_2d_mpjpe_mm']} |"
    )
    print("\n| part (full-body sequences) | lifter | lifter, exact 2D | MediaPipe |")
    print("|---|---|---|---|")
    per = result["full_body_per_part"]
    for p in PART_NAMES:
        print(f"| {p} | {per['lifter'][p]} | {per['lifter_exact_2d'][p]} | {per['mediapipe'][p]} |")
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
