"""Measure the lifter alone (onnxruntime, the shipped network) on posed CMU keypoints.

Draws seeded windows of one split of ``tools/lifter_data.py``'s output the way training does
(random cameras, playback rates, mirror images; tools/lifter_samples.py) and reports, over
the windows the network answers:

* MPJPE (mm) of the root-relative keypoints: the 24 keypoints, and the 14 limb-and-torso
  body keypoints (neck, shoulders, elbows, wrists, hips, knees, ankles, nose);
* the mean angle (degrees) between predicted and true part directions (the 17 POF parts);

with exact 2D, with the detector's noise model (tools/detector_noise.json, at its measured
level) and with that noise plus the detector's failure modes (runs of left/right-swapped
frames, legs-only swaps, the image border cutting the person; tools/lifter_samples.py).
Quoted numbers are on ``--split test`` (docs/lifter.md). Usage:
``python tools/eval_lifter.py --data build/lifter-data --split test [--model FILE]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from lifter_samples import NoiseModel, Pieces, make_batch

from monocap.lift import Lifter
from monocap.lift import normalise as nz

LIMBS = [nz.KEYPOINT_NAMES.index(n) for n in nz.KEYPOINT_NAMES[:14]]


def measure(lifter: Lifter, pieces: Pieces, noise: NoiseModel | None, n: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    errs, errs_limb, angles, confs = [], [], [], []
    done = 0
    while done < n:
        b = make_batch(pieces, noise, rng, min(2048, n - done), lifter.window)
        done += len(b["ok"])
        ok = b["ok"]
        out = lifter.run(b["window"][ok], b["log_scale"][ok])
        d = np.linalg.norm(out["keypoints"] - b["keypoints"][ok], axis=-1)
        errs.append(d.mean(axis=1))
        errs_limb.append(d[:, LIMBS].mean(axis=1))
        cos = np.clip(np.sum(out["directions"] * b["dirs"][ok], axis=-1), -1, 1)
        angles.append(np.degrees(np.arccos(cos)))
        confs.append(out["confidence"])
    ang = np.concatenate(angles)
    conf = np.concatenate(confs)
    return {
        "windows": int(sum(len(e) for e in errs)),
        "mpjpe_mm": round(1000 * float(np.concatenate(errs).mean()), 1),
        "mpjpe_limbs_mm": round(1000 * float(np.concatenate(errs_limb).mean()), 1),
        "angle_deg": round(float(ang.mean()), 2),
        "angle_median_deg": round(float(np.median(ang)), 2),
        # Whether the confidences rank the errors: mean angle of the top and bottom halves.
        "angle_deg_confident_half": round(float(ang[conf >= np.median(conf)].mean()), 2),
        "angle_deg_other_half": round(float(ang[conf < np.median(conf)].mean()), 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("build/lifter-data"))
    ap.add_argument("--split", default="test", choices=("train", "validation", "test"))
    ap.add_argument("--noise", type=Path, default=Path(__file__).with_name("detector_noise.json"))
    ap.add_argument("--model", type=Path, default=None, help="default: the shipped network")
    ap.add_argument("--windows", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the numbers as JSON")
    args = ap.parse_args(argv)
    lifter = Lifter(args.model)
    pieces = Pieces(args.data / f"{args.split}.npz")
    result = {
        "split": args.split,
        "model": str(lifter.path),
        "exact_2d": measure(lifter, pieces, None, args.windows, args.seed),
        "detector_noise": measure(
            lifter,
            pieces,
            NoiseModel(args.noise, 0.0, (1.0, 1.0), failures=False),
            args.windows,
            args.seed,
        ),
        "detector_noise_and_failures": measure(
            lifter, pieces, NoiseModel(args.noise, 0.0, (1.0, 1.0)), args.windows, args.seed
        ),
    }
    text = json.dumps(result, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
