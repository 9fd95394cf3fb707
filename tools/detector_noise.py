"""Measure the default detector's 2D errors on ``monocap synth`` renders (the lifter's noise model).

For each folder given (a ``monocap synth`` output with ``gt.npz`` and a ``monocap detect`` work
directory in ``FOLDER/work``), the detected body and foot keypoints (the lifter's K = 24,
:mod:`monocap.lift.normalise`) are compared with their exact projections. Errors are in units
of the person's box (the larger side of the box around the true body keypoints in the image),
so they carry over to any resolution. Measured, per keypoint and per confidence bin:

* ``error_median`` / ``error_p90``: distance to the truth (box units) of keypoints that are
  detected (confidence >= MIN_CONF), not swapped, in the image;
* ``dropout``: the fraction of keypoints in the image that are not detected, split by whether
  the render says they are visible;
* ``swap``: the fraction of frames whose left and right keypoints of a limb pair are closer to
  the other side's truth (a left/right confusion), per pair;
* ``conf``: the distribution of the confidences of detected keypoints (quantiles).

Writes JSON (default ``tools/detector_noise.json``), which ``tools/train_lifter.py`` reads.
Usage: ``python tools/detector_noise.py build/noise/s0 build/noise/s1 ... [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from monocap.lift import normalise as nz

CONF_BINS = (0.2, 0.5, 0.8, 0.95, 1.01)
QUANTILES = (0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95)


def _pairs() -> list[tuple[int, int]]:
    return [(i, int(j)) for i, j in enumerate(nz.MIRROR) if i < j]


def load_sequence(folder: Path) -> dict[str, np.ndarray]:
    """True and detected keypoints of one synth folder: uv (F, K, 2), conf, visibility."""
    gt = np.load(folder / "gt.npz", allow_pickle=False)
    names = [str(n) for n in gt["keypoint_names"]]
    want = [f"body/{n}" for n in nz.KEYPOINT_NAMES[:18]] + [
        f"{s}_foot/{n[2:]}" for s, n in zip("LLLRRR", nz.KEYPOINT_NAMES[18:], strict=True)
    ]
    idx = [names.index(n) for n in want]
    true_uv = gt["keypoints_2d"][:, idx].astype(np.float64)
    in_image = gt["in_image"][:, idx]
    visible = gt["visible"][:, idx]
    det_uv = np.full_like(true_uv, np.nan)
    det_conf = np.zeros(true_uv.shape[:2])
    for r, f in enumerate(gt["frames"]):
        path = folder / "work" / "detect" / f"{int(f):06d}.npz"
        if not path.is_file():
            continue
        with np.load(path, allow_pickle=False) as d:
            if "body_xy" not in d:
                continue
            uv, conf = nz.stack_keypoints(
                d["body_xy"], d["body_conf"], d["feet_xy"], d["feet_conf"]
            )
        det_uv[r], det_conf[r] = uv, conf
    lo = np.nanmin(true_uv[:, :18], axis=1)
    hi = np.nanmax(true_uv[:, :18], axis=1)
    box = (hi - lo).max(axis=1)
    return {
        "true": true_uv,
        "det": det_uv,
        "conf": np.nan_to_num(det_conf),
        "in_image": in_image,
        "visible": visible,
        "box": box,
    }


def measure(seqs: list[dict[str, np.ndarray]]) -> dict:
    """The noise model (module docstring) over all frames of ``seqs``."""
    true = np.concatenate([s["true"] for s in seqs])
    det = np.concatenate([s["det"] for s in seqs])
    conf = np.concatenate([s["conf"] for s in seqs])
    in_img = np.concatenate([s["in_image"] for s in seqs])
    vis = np.concatenate([s["visible"] for s in seqs])
    box = np.concatenate([s["box"] for s in seqs])
    seen = np.isfinite(det).all(axis=2) & (conf >= nz.MIN_CONF)
    person = seen[:, :18].sum(axis=1) >= 4  # frames where the detector found the person
    err = np.linalg.norm(det - true, axis=2) / box[:, None]
    swapped = np.zeros_like(seen)
    swap_rate = {}
    for a, b in _pairs():
        both = person & seen[:, a] & seen[:, b]
        straight = err[:, a] + err[:, b]
        cross = (
            np.linalg.norm(det[:, a] - true[:, b], axis=1)
            + np.linalg.norm(det[:, b] - true[:, a], axis=1)
        ) / box
        s = both & (cross < 0.5 * straight)
        swapped[:, a] |= s
        swapped[:, b] |= s
        swap_rate[f"{nz.KEYPOINT_NAMES[a]}/{nz.KEYPOINT_NAMES[b]}"] = float(
            s.sum() / max(both.sum(), 1)
        )
    out: dict = {
        "frames": int(len(true)),
        "frames_with_person": int(person.sum()),
        "keypoints": list(nz.KEYPOINT_NAMES),
        "conf_bins": list(CONF_BINS),
        "swap": swap_rate,
        "per_keypoint": {},
    }
    good = person[:, None] & seen & in_img & ~swapped
    for k, name in enumerate(nz.KEYPOINT_NAMES):
        row: dict = {}
        e = err[good[:, k], k]
        row["error_median"] = float(np.median(e)) if len(e) else None
        row["error_p90"] = float(np.quantile(e, 0.9)) if len(e) else None
        row["n"] = int(len(e))
        by_bin = []
        for lo, hi in zip(CONF_BINS[:-1], CONF_BINS[1:], strict=True):
            m = good[:, k] & (conf[:, k] >= lo) & (conf[:, k] < hi)
            eb = err[m, k]
            by_bin.append(
                {
                    "n": int(m.sum()),
                    "median": float(np.median(eb)) if len(eb) else None,
                    "p90": float(np.quantile(eb, 0.9)) if len(eb) else None,
                }
            )
        row["by_conf"] = by_bin
        for label, mask in (("visible", vis[:, k]), ("hidden", ~vis[:, k])):
            m = person & in_img[:, k] & mask
            row[f"dropout_{label}"] = float((~seen[m, k]).mean()) if m.any() else None
        c = conf[person & seen[:, k], k]
        row["conf_quantiles"] = [float(np.quantile(c, q)) for q in QUANTILES] if len(c) else None
        out["per_keypoint"][name] = row
    e_all = err[good]
    out["error_median_all"] = float(np.median(e_all))
    out["error_p90_all"] = float(np.quantile(e_all, 0.9))
    out["error_p99_all"] = float(np.quantile(e_all, 0.99))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("detector_noise.json"))
    args = ap.parse_args(argv)
    model = measure([load_sequence(f) for f in args.folders])
    model["sequences"] = [f.name for f in args.folders]
    args.out.write_text(json.dumps(model, indent=1) + "\n")
    print(
        f"{model['frames_with_person']}/{model['frames']} frames with a person; median error "
        f"{model['error_median_all']:.4f} box, p90 {model['error_p90_all']:.4f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
