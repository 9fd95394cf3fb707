"""Scale on synthetic sequences of retargeted CMU clips: root position and stature errors.

Usage::

    python tools/scale_check.py --clips build/cmu-retarget/validation-s3 --out build/scale \
        --cases 35_01:front:640x360 113_05:three-quarter:1280x720 ... [--frames 24]

For each case (clip:view:size) it renders ``monocap synth --motion CLIP.npz`` (a random
adult shape, seeded by the case's position), runs ``monocap detect``, then ``monocap fit``
three ways (``--pose-prior`` as given): with the template's shape (1.84 m, where the
shape prior used to be centred), with the adult-centred shape prior, and with ``--height`` =
the true stature. It prints, per case and on average, the root
position error (mm, the model root joint's distance from the truth in camera coordinates,
mean over the frames), the fitted stature's error (cm) and body MPJPE / PA-MPJPE from
``monocap eval``. Refuses clips of test subjects: choices are made on validation.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from monocap import pipeline
from monocap.body import load_body_model
from monocap.fit.stature import stature
from monocap.io.npz import write_npz
from monocap.mocap.cmu import parse_clip_name
from monocap.mocap.split import Split, split_of


def root_error_mm(gt: dict, fit_dir: Path) -> float:
    errs = []
    for f in gt["frames"]:
        path = fit_dir / f"{int(f):06d}.npz"
        if path.is_file():
            with np.load(path, allow_pickle=False) as d:
                errs.append(np.linalg.norm(d["joints"][0] - gt["joints"][int(f), 0]))
    return 1000.0 * float(np.mean(errs)) if errs else float("nan")


def scores(work: Path, gt_dir: Path) -> dict:
    options = pipeline.EvalOptions(gt=gt_dir, out=work / "eval.json")
    body = pipeline.evaluate(work, options).scores["groups"]["body"]
    return {"mpjpe_mm": body.get("mpjpe_mm"), "pa_mpjpe_mm": body.get("pa_mpjpe_mm")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=Path, required=True, help="folder of retargeted clips")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cases", nargs="+", required=True, help="CLIP:VIEW:WxH")
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--fps", type=float, default=12.0)
    ap.add_argument("--pose-prior", default="anatomical")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    model = load_body_model()
    results = {}
    for n, case in enumerate(args.cases):
        clip, view, size = case.split(":")
        subject, name = parse_clip_name(clip)
        if split_of(subject) is Split.TEST:
            raise SystemExit(f"{clip}: a test subject; tune on validation subjects only")
        seq = args.out / f"{name}-{view}-{size}"
        clip_dir, gt_dir = seq / "clip", seq / "clip"
        if not (clip_dir / "gt.npz").is_file():
            options = pipeline.SynthOptions(
                motion=str(args.clips / f"{name}.npz"),
                frames=args.frames,
                fps=args.fps,
                view=view,
                size=size,
                seed=n,
                travel="pan",
                format="jpg",
            )
            pipeline.synth(clip_dir, options)
        with np.load(clip_dir / "gt.npz", allow_pickle=False) as d:
            gt = {k: d[k] for k in ("frames", "joints", "phi")}
        true_h = stature(model, gt["phi"].astype(np.float64))
        work = seq / "work"
        if not (work / "detect").is_dir() or not any((work / "detect").glob("*.npz")):
            options = pipeline.DetectOptions(intrinsics=clip_dir / "camera.json", fps=args.fps)
            pipeline.detect(clip_dir / "frames", work, options)
        row = {"true_stature_m": round(true_h, 3)}
        template = seq / "template-shape.npz"  # the 1.84 m template: the old prior's centre
        write_npz(template, {"phi": np.zeros(model.n_shape, np.float32)})
        variants = (
            ("template", {"shape": template}),
            ("adult prior", {}),
            # rounded as the command line it used to write had it
            ("--height", {"height": float(f"{true_h:.4f}")}),
        )
        for label, extra in variants:
            options = pipeline.FitOptions(pose_prior=args.pose_prior, **extra)
            pipeline.fit(work, options, force=True)
            with np.load(work / "fit" / "shape.npz", allow_pickle=False) as d:
                got_h = float(d["stature_m"])
            row[label] = {
                "root_error_mm": round(root_error_mm(gt, work / "fit"), 0),
                "stature_error_cm": round(100 * (got_h - true_h), 1),
                **scores(work, gt_dir),
            }
        results[case] = row
        print(case, json.dumps(row), file=sys.stderr)
    print(
        "| case | true stature (m) | root error (mm): template / adult prior / --height | "
        "stature error (cm): template / adult prior | body MPJPE / PA-MPJPE, --height (mm) |"
    )
    print("|---|---|---|---|---|")
    for case, r in results.items():
        t, a, h = r["template"], r["adult prior"], r["--height"]
        print(
            f"| {case} | {r['true_stature_m']} | {t['root_error_mm']:.0f} / "
            f"{a['root_error_mm']:.0f} / {h['root_error_mm']:.0f} | "
            f"{t['stature_error_cm']} / {a['stature_error_cm']} | "
            f"{h['mpjpe_mm']:.0f} / {h['pa_mpjpe_mm']:.0f} |"
        )
    mean = [
        float(np.mean([r[lab]["root_error_mm"] for r in results.values()]))
        for lab in ("template", "adult prior", "--height")
    ]
    print(f"| **mean** | | {mean[0]:.0f} / {mean[1]:.0f} / {mean[2]:.0f} | | |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
