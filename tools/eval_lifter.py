"""Measure the lifter alone (onnxruntime, the shipped network) on posed CMU keypoints and on
real detections.

Draws seeded windows of one split of ``tools/lifter_data.py``'s output the way training does
(random cameras, playback rates, mirror images; tools/lifter_samples.py) and reports, over
the windows the network answers:

* MPJPE (mm) of the root-relative keypoints: the 24 keypoints, and the 14 limb-and-torso
  body keypoints (neck, shoulders, elbows, wrists, hips, knees, ankles, nose);
* PA-MPJPE (mm) of the 24 keypoints: after each window's own similarity alignment
  (``monocap.evaluate.metrics.procrustes_align``, as fit is scored);
* the mean angle (degrees) between predicted and true part directions (the 17 POF parts);

with exact 2D, with the detector's noise model (tools/detector_noise.json, at its measured
level) and with that noise plus the detector's failure modes (runs of left/right-swapped
frames, legs-only swaps, the image border cutting the person; tools/lifter_samples.py).
``--detected FILE`` (``tools/lifter_detected.py pack``: real detections of ``monocap synth``
renders, as fit hands them to the lifter) adds the same numbers over every frame of those
sequences, windows of consecutive video frames. Quoted numbers are on ``--split test``
(docs/lifter.md). Usage: ``python tools/eval_lifter.py --data build/lifter-data --split test
[--model FILE] [--detected FILE]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from lifter_samples import Detected, NoiseModel, Pieces, make_batch

from monocap.evaluate.metrics import procrustes_align
from monocap.lift import Lifter
from monocap.lift import normalise as nz

LIMBS = [nz.KEYPOINT_NAMES.index(n) for n in nz.KEYPOINT_NAMES[:14]]
CHUNK = 2048  # windows per network call


@dataclass(frozen=True)
class Scores:
    """The lifter's errors over ``windows`` windows (means; ``angle_median_deg`` a median)."""

    windows: int
    mpjpe_mm: float  # the 24 root-relative keypoints
    mpjpe_limbs_mm: float  # the 14 limb-and-torso keypoints
    pa_mpjpe_mm: float  # the 24 keypoints after each window's similarity alignment
    angle_deg: float  # part directions
    angle_median_deg: float
    # Whether the confidences rank the errors: mean angle of the top and bottom halves.
    angle_deg_confident_half: float
    angle_deg_other_half: float


def window_errors(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distances ``(n, K)`` metres of ``pred (n, K, 3)`` from ``truth (n, K, 3)`` (both
    root-relative), and per window ``(n,)`` their mean after aligning that window of ``pred``
    to its truth by a similarity transform (PA)."""
    d = np.linalg.norm(pred - truth, axis=-1)  # (n, K)
    aligned = procrustes_align(pred.astype(np.float64), truth.astype(np.float64))
    return d, np.linalg.norm(aligned - truth, axis=-1).mean(axis=1)


def measure(lifter: Lifter, batches: Iterator[dict[str, np.ndarray]]) -> Scores:
    """The lifter's :class:`Scores` over the answered windows of ``batches``
    (tools/lifter_samples.py's batch dicts)."""
    errs, errs_limb, errs_pa, angles, confs = [], [], [], [], []
    for b in batches:
        ok = b["ok"]
        out = lifter.run(b["window"][ok], b["log_scale"][ok])
        d, pa = window_errors(out["keypoints"], b["keypoints"][ok])
        errs.append(d.mean(axis=1))
        errs_limb.append(d[:, LIMBS].mean(axis=1))
        errs_pa.append(pa)
        cos = np.clip(np.sum(out["directions"] * b["dirs"][ok], axis=-1), -1, 1)
        angles.append(np.degrees(np.arccos(cos)))
        confs.append(out["confidence"])
    ang = np.concatenate(angles)
    conf = np.concatenate(confs)
    mm = lambda parts: round(1000 * float(np.concatenate(parts).mean()), 1)  # noqa: E731
    return Scores(
        windows=int(sum(len(e) for e in errs)),
        mpjpe_mm=mm(errs),
        mpjpe_limbs_mm=mm(errs_limb),
        pa_mpjpe_mm=mm(errs_pa),
        angle_deg=round(float(ang.mean()), 2),
        angle_median_deg=round(float(np.median(ang)), 2),
        angle_deg_confident_half=round(float(ang[conf >= np.median(conf)].mean()), 2),
        angle_deg_other_half=round(float(ang[conf < np.median(conf)].mean()), 2),
    )


def posed_batches(
    pieces: Pieces, noise: NoiseModel | None, n: int, seed: int, window: int
) -> Iterator[dict[str, np.ndarray]]:
    """``n`` seeded windows of posed keypoints, in chunks (training's sampling)."""
    rng = np.random.default_rng(seed)
    done = 0
    while done < n:
        b = make_batch(pieces, noise, rng, min(CHUNK, n - done), window)
        done += len(b["ok"])
        yield b


def detected_batches(det: Detected, window: int) -> Iterator[dict[str, np.ndarray]]:
    """One window centred on every frame of the packed detections, unaugmented, in chunks."""
    for lo in range(0, det.n, CHUNK):
        yield det.batch(None, 0, window, centre=np.arange(lo, min(lo + CHUNK, det.n)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("build/lifter-data"))
    ap.add_argument("--split", default="test", choices=("train", "validation", "test"))
    ap.add_argument("--noise", type=Path, default=Path(__file__).with_name("detector_noise.json"))
    ap.add_argument("--model", type=Path, default=None, help="default: the shipped network")
    ap.add_argument("--windows", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--detected", type=Path, default=None, help="also: packed detections of this split"
    )
    ap.add_argument("--out", type=Path, default=None, help="also write the numbers as JSON")
    args = ap.parse_args(argv)
    lifter = Lifter(args.model)
    pieces = Pieces(args.data / f"{args.split}.npz")
    noises = {
        "exact_2d": None,
        "detector_noise": NoiseModel(args.noise, 0.0, (1.0, 1.0), failures=False),
        "detector_noise_and_failures": NoiseModel(args.noise, 0.0, (1.0, 1.0)),
    }
    result: dict = {"split": args.split, "model": str(lifter.path)}
    for name, noise in noises.items():
        batches = posed_batches(pieces, noise, args.windows, args.seed, lifter.window)
        result[name] = asdict(measure(lifter, batches))
    if args.detected is not None:
        det = Detected(args.detected)
        result["detected"] = {
            "file": str(args.detected),
            "sequences": det.sequences,
            **asdict(measure(lifter, detected_batches(det, lifter.window))),
        }
    text = json.dumps(result, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
