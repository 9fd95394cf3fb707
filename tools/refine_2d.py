"""Where refine's body keypoints leave the detections: per keypoint and by how fast the
detections move, fit against refine, on a refined work directory (no ground truth needed)::

    python tools/refine_2d.py build/real/sports2d-demo

Printed: the median 2D distance (px) of each body keypoint to its detection (confidence at
least ``monocap.evaluate.selfcheck.DETECT_MIN_CONF``), fit / fit + 6 Hz Butterworth /
refine; then, for the legs (knees and ankles), the same medians binned by the detections'
own acceleration (px/frame^2, their second difference): whether refine's extra distance
comes from frames where the detections jump (a fast motion or the detector's jitter) or
from everywhere.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from acc_common import stage_predictions

from monocap import skeleton

BODY_NAMES = skeleton.BODY_KEYPOINTS
LEGS = ("R_knee", "R_ankle", "L_knee", "L_ankle")
BINS = (0.0, 3.0, 6.0, 10.0, 20.0, np.inf)  # px/frame^2 of the detections


def distances(work: Path) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per stage ``(F, 18)`` px distances (NaN where not scored) and the detections
    ``(F, 18, 2)`` px."""
    from monocap.evaluate.selfcheck import DETECT_MIN_CONF, REPROJ_GROUPS, SLICES

    _, _, preds = stage_predictions(work)
    cols = np.concatenate(
        [np.arange(SLICES[p].start, SLICES[p].stop) for p in REPROJ_GROUPS["body"]]
    )
    if len(cols) != len(BODY_NAMES):
        raise SystemExit(f"expected {len(BODY_NAMES)} body keypoints, got {len(cols)}")
    out = {}
    for name, p in preds.items():
        d = np.linalg.norm(p.points_2d - p.detect_2d, axis=-1)[:, cols]
        ok = p.valid_3d[:, cols] & (p.detect_conf[:, cols] >= DETECT_MIN_CONF) & np.isfinite(d)
        out[name] = np.where(ok, d, np.nan)
    return out, preds["fit"].detect_2d[:, cols]


def detection_acceleration(det: np.ndarray) -> np.ndarray:
    """``(F, n)`` px/frame^2: the norm of the second difference of the detections ``(F, n,
    2)`` px at each interior frame, NaN at the first and last frame."""
    acc = np.full(det.shape[:2], np.nan)
    acc[1:-1] = np.linalg.norm(det[:-2] - 2.0 * det[1:-1] + det[2:], axis=-1)
    return acc


def binned(
    fit: np.ndarray, refine: np.ndarray, acc: np.ndarray, bins: tuple[float, ...] = BINS
) -> list[tuple[float, float, int, float, float]]:
    """Per bin ``[lo, hi)`` of ``acc`` (any shape, px/frame^2), the samples where fit's and
    refine's distances (same shape, px, NaN: not scored) and ``acc`` are all finite: ``(lo,
    hi, count, fit's median, refine's median)``; empty bins are left out."""
    ok = np.isfinite(fit) & np.isfinite(refine) & np.isfinite(acc)
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        m = ok & (acc >= lo) & (acc < hi)
        if m.any():
            rows.append(
                (lo, hi, int(m.sum()), float(np.median(fit[m])), float(np.median(refine[m])))
            )
    return rows


def report(work: Path) -> list[str]:
    d, det = distances(work)
    stages = ("fit", "butterworth", "refine")
    lines = [f"{work}: median 2D distance (px), fit / Butterworth / refine"]
    lines.append("all body: " + " / ".join(f"{np.nanmedian(d[s]):.2f}" for s in stages))
    for k, name in enumerate(BODY_NAMES):
        lines.append(
            f"  {name:11s} " + " / ".join(f"{np.nanmedian(d[s][:, k]):.1f}" for s in stages)
        )
    legs = [BODY_NAMES.index(n) for n in LEGS]
    acc = detection_acceleration(det[:, legs])
    lines.append("legs by the detections' acceleration (px/frame^2): samples, fit / refine")
    for lo, hi, n, f, r in binned(d["fit"][:, legs], d["refine"][:, legs], acc):
        lines.append(f"  {lo:g}-{hi:g}: {n}, {f:.1f} / {r:.1f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("work", type=Path, nargs="+", help="refined work directories")
    a = ap.parse_args(argv)
    for work in a.work:
        if not (work / "refine").is_dir():
            raise SystemExit(f"{work}: no refine/ folder (run monocap refine first)")
        print("\n".join(report(work)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
