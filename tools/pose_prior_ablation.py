"""Ablation of the pose prior: fits of synthetic measurements of real (validation) poses.

Usage::

    python tools/pose_prior_ablation.py build/cmu-retarget/validation-s3 --frames 120 \
        [--priors anatomical learned both] [--weights 50 200 800] [--json OUT.json]

Draws clean frames of the retargeted VALIDATION clips (a clip of another split is refused),
each with a random adult shape (as ``monocap synth`` draws them), a random heading all
round, 3-4.5 m from a 1280x720 camera; makes the fitter's measurements with the body model
(``monocap.fit.synthetic``: body and foot keypoints with Gaussian pixel noise, body POFs
tilted by a fixed angle, a fraction of keypoints missing with their parts), fits every frame
cold with the true shape under each prior setting, and prints the body MPJPE (mm, 3D body
and foot keypoints after aligning the mid-hip points) and PA-MPJPE (after a similarity
alignment), mean over the frames. Seeded: the same arguments print the same table.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from monocap.body import BodyParams, lbs, load_body_model, rest_joints
from monocap.evaluate.metrics import mpjpe, pa_mpjpe
from monocap.evaluate.synth import random_shape
from monocap.fit.frame import FitSettings, fit_measurements
from monocap.fit.model import KeypointModel
from monocap.fit.pose_prior import POSE_PRIORS
from monocap.fit.synthetic import synthetic_measurements
from monocap.fit.terms import Weights
from monocap.mocap.retarget import load_retargeted
from monocap.mocap.split import Split, split_of

SIZE = (1280, 720)
FOCAL = float(np.hypot(*SIZE))


def sample_poses(folder: Path, n: int, rng: np.random.Generator) -> list[tuple[str, np.ndarray]]:
    """``n`` clean validation frames ``(clip name, theta (J, 3))``, spread over the clips."""
    pool = []
    for path in sorted(folder.glob("*.npz")):
        rc = load_retargeted(path)
        if split_of(rc.subject) is not Split.VALIDATION:
            raise SystemExit(f"{path}: subject {rc.subject} is not a validation subject")
        pool += [(rc.name, rc.theta[i]) for i in np.flatnonzero(rc.valid)]
    pick = rng.choice(len(pool), size=min(n, len(pool)), replace=False)
    return [pool[i] for i in sorted(pick)]


def scene(model, theta: np.ndarray, rng: np.random.Generator) -> BodyParams:
    """The pose turned to a random heading, a random adult shape, 3-4.5 m away."""
    theta = np.array(theta, dtype=np.float64)
    yaw = lbs.rodrigues(np.array([[0.0, rng.uniform(-np.pi, np.pi), 0.0]]))[0]
    theta[0] = lbs.rotation_log((yaw @ lbs.rodrigues(theta[:1])[0])[None])[0]
    phi = random_shape(model.n_shape, 0.5, rng)
    anchor = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.2), rng.uniform(3.0, 4.5)])
    t = anchor - rest_joints(model, phi)[0]
    return BodyParams(theta, t, phi, np.zeros(model.n_expr))


def errors(pred: np.ndarray, true: np.ndarray, hips: tuple[int, int]) -> tuple[float, float]:
    """MPJPE after aligning the mid-hip points, and PA-MPJPE, both mm, of ``(K, 3)`` points."""
    return mpjpe(pred[None], true[None], hips), pa_mpjpe(pred[None], true[None])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("validation", type=Path, help="retargeted validation clips")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--priors", nargs="+", default=list(POSE_PRIORS), choices=POSE_PRIORS)
    ap.add_argument("--weights", type=float, nargs="+", default=[200.0], help="prior_learned")
    ap.add_argument("--noise-px", type=float, default=4.0)
    ap.add_argument("--noise-deg", type=float, default=12.0)
    ap.add_argument("--drop", type=float, default=0.15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    model = load_body_model()
    km = KeypointModel(model)
    rng = np.random.default_rng(args.seed)
    poses = sample_poses(args.validation, args.frames, rng)
    cases = []
    for _, theta in poses:
        truth = scene(model, theta, rng)
        meas = synthetic_measurements(
            km,
            truth,
            (FOCAL, FOCAL, (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2),
            rng,
            noise_px=args.noise_px,
            noise_deg=args.noise_deg,
            drop=args.drop,
            groups=("body", "L_foot", "R_foot"),
            pof_groups=("body",),
        )
        cases.append((truth, meas))
    rows = km.slices["body"].start, km.slices["R_foot"].stop
    names = km.model.keypoints["body"].names
    hips = (names.index("L_hip"), names.index("R_hip"))
    settings = [("anatomical", None)] if "anatomical" in args.priors else []
    settings += [(p, w) for p in args.priors if p != "anatomical" for w in args.weights]
    results = {}
    for prior, weight in settings:
        w = Weights() if weight is None else dataclasses.replace(Weights(), prior_learned=weight)
        fs = FitSettings(weights=w, pose_prior=prior)
        errs, t0 = [], time.process_time()
        for truth, meas in cases:
            intr = (FOCAL, FOCAL, (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2)
            fit, _, _ = fit_measurements(km, meas, intr, SIZE, truth.phi, fs)
            pred = km.keypoints(fit.params)[rows[0] : rows[1]]
            true = km.keypoints(truth)[rows[0] : rows[1]]
            errs.append(errors(pred, true, hips))
        e = np.asarray(errs)
        key = prior if weight is None else f"{prior} (weight {weight:g})"
        results[key] = {
            "mpjpe_mm": round(float(e[:, 0].mean()), 1),
            "pa_mpjpe_mm": round(float(e[:, 1].mean()), 1),
            "cpu_ms_per_cold_fit": round(1000 * (time.process_time() - t0) / len(cases), 1),
        }
        print(f"{key}: {results[key]}", file=sys.stderr)
    print("| pose prior | body MPJPE (mm) | PA-MPJPE (mm) | CPU ms per cold fit |")
    print("|---|---|---|---|")
    for key, r in results.items():
        print(f"| {key} | {r['mpjpe_mm']} | {r['pa_mpjpe_mm']} | {r['cpu_ms_per_cold_fit']} |")
    if args.json:
        meta = vars(args) | {"validation": str(args.validation), "json": str(args.json)}
        args.json.write_text(json.dumps({"settings": meta, "results": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
