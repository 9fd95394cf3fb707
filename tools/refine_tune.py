"""Refine under other settings on work directories fitted once: for choosing its weights.

tools/val_sequences.py fits (and refines) the validation sequences; this tool reruns only
refine, in this process, on copies that share a fit (``FOLDER/<label>/<fit>/``, made by
``val_sequences.py score FOLDER --name <fit>``) or on fitted work directories of real clips
(``--work``), with any field of :class:`monocap.refine.settings.RefineSettings` changed::

    python tools/refine_tune.py build/val --fit base --config default root1:weights.root=1
    python tools/refine_tune.py --work build/real/sports2d --config huber4:weights.robust_px=4

Each configuration refines into ``<label>/<name>/`` (meta.json copied, detect/ and fit/
linked to the fitted copy); the configurations of one sequence share its views, flow
correspondences and vertex linearisations (they do not depend on the window's weights),
so a configuration after the first costs only the window solves. Printed: per sequence
fit / fit + 6 Hz Butterworth / refine, with ground truth body MPJPE / PA-MPJPE / root
error / acceleration error (mm; beside it the truth's own root-relative acceleration),
and always the median 2D distance of the body keypoints to the detections (px) and the
body's root-relative acceleration (mm/frame^2); then how
many sequences meet each target of issue #14 (acceleration error <= 0.7 x Butterworth's,
MPJPE, PA-MPJPE and root no worse than fit's; 2D <= 1.05 x and acceleration <= 0.5 x
fit's). Written to ``--json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

# One BLAS thread, set before numpy loads: the window's products (a few hundred rows by
# 72 columns) and its banded solve took 10-70x the CPU time with OpenBLAS's threads on
# the shared 2-core machine (one window evaluation 1.34 s against 0.13 s), and the
# benchmark (bench/refine.py) measures one thread too.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402  (after the thread count)
from acc_common import linked_work, stage_predictions  # noqa: E402

GT_METRICS = ("mpjpe_mm", "pa_mpjpe_mm", "root_error_mm", "accel_error_mm")
STAGES = ("fit", "butterworth", "refine")


def parse_value(text: str):
    """``1e3`` -> float, ``true`` -> bool, ``12`` -> int, else the string."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _put(obj, names: list[str], value, item: str):
    if not hasattr(obj, names[0]):
        raise SystemExit(f"--set {item}: {type(obj).__name__} has no {names[0]}")
    if len(names) == 1:
        return dataclasses.replace(obj, **{names[0]: value})
    return dataclasses.replace(
        obj, **{names[0]: _put(getattr(obj, names[0]), names[1:], value, item)}
    )


def with_overrides(settings, assignments: list[str]):
    """``settings`` (a frozen dataclass) with dotted fields set: ``weights.root=1``."""
    for item in assignments:
        key, _, value = item.partition("=")
        settings = _put(settings, key.split("."), parse_value(value), item)
    return settings


def linked_copy(fitted: Path, target: Path) -> None:
    """``target`` with fitted's meta.json and links to its detect/ and fit/ (no refine/)."""
    linked_work(fitted, target, ("detect", "fit"))


def fit_missing(root: Path, fitted: Path) -> None:
    """Fit ``root/work``'s detections into ``fitted`` with the default fit, resuming what
    is there (as tools/val_sequences.py ``score`` does: meta copied, detect linked)."""
    from monocap import pipeline

    if not (fitted / "meta.json").is_file():
        linked_work(root / "work", fitted)
    pipeline.fit(fitted)


class _Shared:
    """What does not depend on the window's weights, kept across configurations of one
    sequence: the frames' views, the pairs' correspondences, the vertex linearisations
    (keyed by frame index; valid while the pair and flow settings are the same)."""

    def __init__(self) -> None:
        self.pairs: dict = {}
        self.lins: dict = {}
        self.key = None


def refine_in_process(work: Path, settings, kmodel, shared: _Shared | None = None) -> float:
    """Refine ``work`` with ``settings``; seconds taken. With ``shared``, the
    correspondences and linearisations of an earlier run with the same pair settings are
    reused (only the windows are solved again)."""
    from monocap.pipeline.context import context_for_work
    from monocap.refine.stage import RefineStage
    from monocap.stage import run_stage

    t0 = time.perf_counter()
    ctx = context_for_work(work, needs_frames=True)
    selected = ctx.meta.selected()
    stage = RefineStage(kmodel, "default", settings, selected)
    key = (settings.pairs, settings.n_vertices, settings.min_tracked, settings.segmentation)
    if shared is not None and shared.key == key:
        make_views, pair, lin = stage._make_views, stage._pair, stage._lin

        def cached_views(ctx_, indices, frames):
            if any(i not in shared.pairs for i in indices[:-1]):
                make_views(ctx_, indices, frames)

        def cached_pair(a, fa, b, fb):
            if a not in shared.pairs:
                shared.pairs[a] = pair(a, fa, b, fb)
            return shared.pairs[a]

        def cached_lin(index, frame):
            if index not in shared.lins:
                shared.lins[index] = lin(index, frame)
            return shared.lins[index]

        stage._make_views, stage._pair, stage._lin = cached_views, cached_pair, cached_lin
    elif shared is not None:
        shared.key, shared.pairs, shared.lins = key, {}, {}
        return refine_in_process(work, settings, kmodel, shared)
    run_stage(stage, ctx, selected, force=True, progress=False)
    return time.perf_counter() - t0


def score(work: Path, gt_path: Path | None) -> dict:
    """Per stage: the self-check figures (2D px, accel) and, with ground truth, body scores."""
    from monocap.evaluate.groundtruth import load_ground_truth
    from monocap.evaluate.predictions import load_predictions
    from monocap.evaluate.score import evaluate
    from monocap.evaluate.selfcheck_work import check_arrays, filtered

    meta, _, preds = stage_predictions(work)
    cam = np.array([meta.camera.fx, meta.camera.fy, meta.camera.cx, meta.camera.cy])
    truth = load_ground_truth(gt_path) if gt_path is not None else None
    out = {}
    for name, pred in preds.items():
        check = check_arrays(name, pred, meta.fps, {})
        row = {"median_2d_px": check.reprojection_px["body"].median}
        row["accel_mm"] = check.accel_mm["body"]
        if truth is not None:
            sub = load_predictions(work, "refine" if name == "refine" else "fit", truth.frames)
            if name == "butterworth":
                sub = filtered(sub, cam, meta.fps)
            body = evaluate(truth, sub, in_image_only=True).groups["body"]
            row.update({m: float(getattr(body, m)) for m in GT_METRICS})
            row["truth_accel_mm"] = float(body.jitter_gt_mm)  # the truth's own acceleration
        out[name] = row
    return out


def verdicts(r: dict) -> dict[str, bool]:
    """Issue #14's targets on one sequence's scores (those measurable there: an upper-body
    shot has no root-relative 3D score, its hips being out of the image)."""
    f, b, x = r["fit"], r["butterworth"], r["refine"]
    out = {
        "2d<=1.05fit": x["median_2d_px"] <= 1.05 * f["median_2d_px"],
        "acc<=0.5fit": x["accel_mm"] <= 0.5 * f["accel_mm"],
    }
    if np.isfinite(x.get("mpjpe_mm", np.nan)):
        out["accerr<=0.7bw"] = x["accel_error_mm"] <= 0.7 * b["accel_error_mm"]
        out["mpjpe<=fit"] = x["mpjpe_mm"] <= f["mpjpe_mm"] + 0.05
        out["pa<=fit"] = x["pa_mpjpe_mm"] <= f["pa_mpjpe_mm"] + 0.05
        out["root<=fit"] = x["root_error_mm"] <= f["root_error_mm"] + 0.05
    return out


def table(name: str, results: dict[str, dict]) -> list[str]:
    keys = [*GT_METRICS, "median_2d_px", "accel_mm"]
    keys = [k for k in keys if all(k in r["refine"] for r in results.values())]
    short = {
        "mpjpe_mm": "MPJPE",
        "pa_mpjpe_mm": "PA",
        "root_error_mm": "root",
        "accel_error_mm": "accerr",
        "median_2d_px": "2D",
        "accel_mm": "acc",
    }
    lines = [f"{name}: fit / Butterworth / refine"]
    lines.append("| sequence | " + " | ".join(short[k] for k in keys) + " | misses |")
    lines.append("|---|" + "---|" * (len(keys) + 1))
    for seq, r in results.items():
        cells = [" / ".join(f"{r[s][k]:.1f}" for s in STAGES) for k in keys]
        if "truth_accel_mm" in r["refine"]:
            cells[keys.index("accel_error_mm")] += f" (truth {r['refine']['truth_accel_mm']:.1f})"
        miss = [k for k, ok in verdicts(r).items() if not ok]
        lines.append(f"| {seq} | " + " | ".join(cells) + f" | {' '.join(miss)} |")
    mean = {
        s: {k: float(np.nanmean([r[s][k] for r in results.values()])) for k in keys} for s in STAGES
    }
    cells = [" / ".join(f"{mean[s][k]:.1f}" for s in STAGES) for k in keys]
    lines.append("| **mean** | " + " | ".join(cells) + " | |")
    counts: dict[str, list[int]] = {}
    for r in results.values():
        for k, ok in verdicts(r).items():
            counts.setdefault(k, []).append(int(ok))
    lines.append("met: " + ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in counts.items()))
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, nargs="?", help="prepared validation folder")
    ap.add_argument("--fit", help="the fitted copies' name in FOLDER/<label>/")
    ap.add_argument("--work", type=Path, nargs="*", default=[], help="fitted work dirs")
    ap.add_argument("--fit-missing", action="store_true", help="fit FOLDER's copies first")
    ap.add_argument("--skip", nargs="*", default=[], help="labels to leave out")
    ap.add_argument("--only", nargs="*", default=None, help="labels to run (default: all)")
    ap.add_argument(
        "--config",
        nargs="+",
        required=True,
        help="NAME or NAME:field=value,field=value (several: each refines every sequence)",
    )
    ap.add_argument("--json", type=Path, help="write the scores here (one file per config)")
    a = ap.parse_args(argv)
    from monocap.body import load_body_model
    from monocap.fit.model import KeypointModel
    from monocap.refine.settings import RefineSettings

    configs = {}
    for text in a.config:
        name, _, sets = text.partition(":")
        configs[name] = ([x for x in sets.split(",") if x], None)
        configs[name] = (configs[name][0], with_overrides(RefineSettings(), configs[name][0]))
    kmodel = KeypointModel(load_body_model())
    jobs: list[tuple[str, Path, Path | None, Path]] = []  # label, fitted, gt, where configs go
    if a.folder is not None:
        if not a.fit:
            raise SystemExit("FOLDER needs --fit NAME")
        for done in sorted(a.folder.glob("*/done")):
            root = done.parent
            if (a.only is not None and root.name not in a.only) or root.name in a.skip:
                continue
            if a.fit_missing:
                fit_missing(root, root / a.fit)
            jobs.append((root.name, root / a.fit, root / "clip" / "gt.npz", root))
    for w in a.work:
        jobs.append((w.name, w, None, w.parent))
    results: dict[str, dict] = {name: {} for name in configs}
    for label, fitted, gt, where in jobs:
        shared = _Shared()
        for name, (_, settings) in configs.items():
            target = where / (name if gt is not None else f"{fitted.name}-{name}")
            linked_copy(fitted, target)
            secs = refine_in_process(target, settings, kmodel, shared)
            results[name][label] = {**score(target, gt), "seconds": secs}
            print(f"{label} {name}: {secs:.1f} s", file=sys.stderr, flush=True)
    for name, (sets, _) in configs.items():
        print("\n".join(table(f"{name} ({' '.join(sets) or 'defaults'})", results[name])))
        print()
        if a.json:
            path = a.json.with_name(f"{a.json.stem}-{name}.json")
            path.write_text(json.dumps({"set": sets, "results": results[name]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
