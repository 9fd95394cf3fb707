"""fit, fit + 6 Hz Butterworth and refine side by side on prepared work directories.

Each argument is a folder with ``work/`` (detect and fit done) and, for synthetic
sequences, ``seq/gt.npz`` (``monocap synth``). refine runs on ``work/`` when it has no
results yet (``--force`` reruns it; :func:`monocap.pipeline.refine`, in this process). Printed,
and written as JSON with ``--json``: per sequence and stage, with ground truth the body's
acceleration error, MPJPE, PA-MPJPE (mm) and root error (mm), and without it (every
sequence) the median 2D distance of the body keypoints to the detections (px) and the body's
root-relative acceleration (mm/frame^2), the figures of ``monocap eval WORK``; and for fit
and refine the largest frame-to-frame jump of the expression weights and of the finger
rotations (a part lost and snapped to neutral shows there). ``--tables`` prints the Markdown
tables of docs/refine.md from the folders' ``compare.json``.

    python tools/refine_compare.py build/refine-eval/test-* --json out.json
    python tools/refine_compare.py build/refine-eval/test-* --tables
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from acc_common import stage_options, stage_predictions

from monocap import pipeline
from monocap.evaluate import score
from monocap.evaluate.groundtruth import load_ground_truth
from monocap.evaluate.selfcheck_work import check_arrays
from monocap.io.workdir import WorkDir

STAGES = ("fit", "butterworth", "refine")


def run_refine(work: Path, force: bool, extra: list[str]) -> float:
    if (work / "refine").is_dir() and not force:
        return float("nan")
    options = stage_options("refine", extra)  # as `monocap refine` parses them
    t0 = time.perf_counter()
    done = pipeline.refine(work, options, force=force)
    if done.all_failed:
        raise SystemExit(f"{work}: refine failed on every frame")
    return time.perf_counter() - t0


def snaps(work: Path, stage: str, frames: np.ndarray, hand_joints: list[int]) -> dict:
    """Largest frame-to-frame change of the expression weights and of the finger rotations
    (rad, norm over the part), and frames whose expression is exactly zero: the signature of
    a part lost and snapped to neutral."""
    w = WorkDir(work)
    sig, fing = [], []
    for f in frames:
        rec = w.read_frame(stage, int(f), ("sigma", "theta"))
        if rec is None:
            continue
        sig.append(np.asarray(rec["sigma"], float))
        fing.append(np.asarray(rec["theta"], float)[hand_joints].reshape(-1))
    sig, fing = np.array(sig), np.array(fing)
    return {
        "expr_jump": float(np.linalg.norm(np.diff(sig, axis=0), axis=1).max()),
        "expr_zero_frames": int((np.abs(sig).max(axis=1) == 0).sum()),
        "finger_jump": float(np.linalg.norm(np.diff(fing, axis=0), axis=1).max()),
    }


def compare(folder: Path) -> dict:
    work = folder / "work"
    meta, frames, preds = stage_predictions(work)
    out: dict = {"frames": len(frames), "fps": meta.fps}
    from monocap.body import load_body_model

    m = load_body_model()
    hands = [j for g in ("L_hand", "R_hand") for j in m.joint_groups[g]]
    out["parts"] = {st: snaps(work, st, frames, hands) for st in ("fit", "refine")}
    gt_path = folder / "seq" / "gt.npz"
    gt = load_ground_truth(gt_path) if gt_path.is_file() else None
    for name, pred in preds.items():
        row = {}
        check = check_arrays(name, pred, meta.fps, {})
        row["median_2d_px"] = check.reprojection_px["body"].median
        row["accel_mm"] = check.accel_mm["body"]
        if gt is not None:
            body = score.evaluate(gt, pred).groups["body"]
            row["accel_error_mm"] = body.accel_error_mm
            row["mpjpe_mm"] = body.mpjpe_mm
            row["pa_mpjpe_mm"] = body.pa_mpjpe_mm
            row["root_error_mm"] = body.root_error_mm
        out[name] = row
    return out


def tables(results: dict[str, dict]) -> list[str]:
    """Markdown tables of :func:`compare` results: with ground truth, then without."""
    synth = {k: v for k, v in results.items() if "accel_error_mm" in v["fit"]}
    lines = [
        "| sequence | accel error (fit / Butterworth / refine), mm/frame^2 | MPJPE, mm | "
        "PA-MPJPE, mm | root error, mm |",
        "|---|---|---|---|---|",
    ]
    keys = ("accel_error_mm", "mpjpe_mm", "pa_mpjpe_mm", "root_error_mm")
    for name, r in [*synth.items(), ("**mean**", None)]:
        if r is None:
            if not synth:
                break
            r = {
                st: {k: float(np.mean([v[st][k] for v in synth.values()])) for k in keys}
                for st in STAGES
            }
        cells = [" / ".join(f"{r[st][k]:.1f}" for st in STAGES) for k in keys]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| sequence | frames | median 2D distance to detections (fit / Butterworth / refine), px "
        "| body acceleration, mm/frame^2 | refine / fit |",
        "|---|---|---|---|---|",
    ]
    for name, r in results.items():
        d = [r[st]["median_2d_px"] for st in STAGES]
        a = [r[st]["accel_mm"] for st in STAGES]
        lines.append(
            f"| {name} | {r['frames']} | "
            + " / ".join(f"{v:.1f}" for v in d)
            + " | "
            + " / ".join(f"{v:.1f}" for v in a)
            + f" | 2D x{d[2] / d[0]:.2f}, accel x{a[2] / a[0]:.2f} |"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--force", action="store_true", help="rerun refine")
    ap.add_argument("--json", type=Path, help="write the figures here")
    ap.add_argument("--refine-args", default="", help="extra arguments for monocap refine")
    ap.add_argument(
        "--tables", action="store_true", help="only print Markdown tables of FOLDER/compare.json"
    )
    a = ap.parse_args()
    if a.tables:
        res = {f.name: json.loads((f / "compare.json").read_text()) for f in a.folders}
        print("\n".join(tables({k: v[k] for v in res.values() for k in v})))
        return
    results = {}
    for folder in a.folders:
        secs = run_refine(folder / "work", a.force, a.refine_args.split())
        res = compare(folder)
        res["refine_seconds"] = secs
        results[folder.name] = res
        keys = [k for k in res["fit"]]
        print(f"{folder.name} ({res['frames']} frames, refine {secs:.1f} s)")
        print("  " + " ".join(f"{k:>15}" for k in ["stage", *keys]))
        for st in STAGES:
            print("  " + " ".join([f"{st:>15}", *(f"{res[st][k]:15.1f}" for k in keys)]))
        for st, v in res["parts"].items():
            print(f"  {st}: " + ", ".join(f"{k} {x:.3g}" for k, x in v.items()))
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
