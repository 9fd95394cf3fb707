"""Validation sequences for choices: CMU clips of the VALIDATION subjects rendered by
``monocap synth``, detected once, then fitted (and refined) under any options and scored.

tools/accuracy.py measures on the test subjects, which no choice may see; this tool is its
twin on ``monocap.mocap.split.VALIDATION_SUBJECTS`` for choosing defaults and weights. The
segments are picked by the same motion statistics as the unseen section
(tools/acc_unseen.py ``pick_segments``), in the same views and sizes, plus two upper-body
framings (webcam-like shots) and a front walk::

    python tools/val_sequences.py prepare --out build/val           # synth + detect, once
    python tools/val_sequences.py score build/val --name lifter -- --pof-source lifter
    python tools/val_sequences.py score build/val --name mp --refine -- --pof-source mediapipe

``prepare`` writes ``OUT/<label>/clip`` (the render and gt.npz) and ``OUT/<label>/work``
(meta.json and detect/). ``score`` fits a copy of each work directory that shares its
detections (``OUT/<label>/<name>/``) with the fit options after ``--`` (and refines it
with ``--refine-options`` when ``--refine``), scores fit, fit + 6 Hz Butterworth and refine
against gt.npz, prints a Markdown table (body MPJPE / PA-MPJPE / root error / acceleration
error, mm; the fitted stature's error, cm) and writes ``OUT/<name>.json``. ``--true-height``
fits each sequence with ``--height`` = its true stature (the root error's target).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from acc_common import REPO, checked, linked_work, mean, stage_options
from acc_synthetic import Sequence, butterworth_eval, synth_and_detect
from acc_unseen import FPS, PLAN, WINDOW, pick_segments, retarget_segment

from monocap import pipeline

# (kind, view, size, travel, framing): the unseen plan, two upper-body shots, a front walk.
VAL_PLAN: tuple[tuple[str, str, str, str, str], ...] = (
    *((k, v, s, t, "full") for k, v, s, t in PLAN),
    ("reach", "front", "640x360", "keep", "upper"),
    ("sit", "three-quarter", "1280x720", "keep", "upper"),
    ("walk", "front", "640x360", "remove", "full"),
)
METRICS = ("mpjpe_mm", "pa_mpjpe_mm", "root_error_mm", "accel_error_mm")
# The other groups' scores kept for fit (a choice about hands or faces must see them).
PART_METRICS = {"hands": ("mpjpe_mm", "pa_mpjpe_mm"), "face": ("mpjpe_mm", "pa_mpjpe_mm")}


def label_of(kind: str, view: str, size: str, framing: str) -> str:
    upper = "-upper" if framing == "upper" else ""
    return f"{kind}-{view}{upper}-{size.split('x')[1]}p"


def current_detections(work: Path) -> bool:
    """Whether ``work`` has detections and all of them are current (a record of an older
    schema, docs/format.md, is not: it is detected again)."""
    from monocap.io.workdir import Freshness, WorkDir

    wd = WorkDir(work)
    indices = wd.frame_indices("detect") if (work / "detect").is_dir() else []
    fresh = Freshness(wd)
    return bool(indices) and all(fresh.current("detect", i) for i in indices)


def prepare(data: Path, out: Path) -> None:
    """Pick, retarget, render and detect every validation sequence (skips finished ones)."""
    from monocap.mocap.split import VALIDATION_SUBJECTS

    out.mkdir(parents=True, exist_ok=True)
    seg_path = out / "segments.json"
    if seg_path.is_file():
        segments = {k: tuple(v) for k, v in json.loads(seg_path.read_text()).items()}
    else:
        print("choosing segments on the validation subjects ...", file=sys.stderr)
        segments = pick_segments(data, VALIDATION_SUBJECTS)
        seg_path.write_text(json.dumps(segments, indent=1))
    for i, (kind, view, size, travel, framing) in enumerate(VAL_PLAN):
        if kind not in segments:
            continue
        name, start = segments[kind]
        label = label_of(kind, view, size, framing)
        root = out / label
        if (root / "done").is_file() and current_detections(root / "work"):
            continue
        motion = out / "motions" / f"{name}_{start}.npz"
        if not motion.is_file():
            print(f"retargeting {name} from frame {start} ...", file=sys.stderr)
            retarget_segment(data, name, start, motion)
        seq = Sequence(
            name=label,
            seed=200 + i,
            motion=str(motion),
            view=view,
            framing=framing,
            size=size,
            frames=WINDOW,
            fps=FPS,
            travel=travel,
        )
        print(f"{label}: synth + detect ...", file=sys.stderr, flush=True)
        synth_and_detect(seq, root / "clip", root / "work")
        (root / "done").write_text(json.dumps({"clip": name, "start": start}))


def true_stature(clip: Path) -> float:
    """The rendered person's stature (m): the body model's rest height with gt.npz's shape."""
    import numpy as np

    from monocap.body import load_body_model
    from monocap.fit.stature import stature

    with np.load(clip / "gt.npz", allow_pickle=False) as d:
        return stature(load_body_model(), d["phi"].astype(np.float64))


def fitted_stature(work: Path) -> float:
    """The stature (m) fit estimated (``fit/shape.npz``)."""
    import numpy as np

    with np.load(work / "fit" / "shape.npz", allow_pickle=False) as d:
        return float(d["stature_m"])


def score_one(
    root: Path,
    name: str,
    fit_opts: list[str],
    refine_opts: list[str] | None,
    true_height: bool = False,
):
    """Fit (and refine) a copy of ``root/work`` sharing its detections; body scores, fit's
    hand and face scores, and the fitted stature's error (cm). ``true_height``: fit with
    ``--height`` = the true stature."""
    work = linked_work(root / "work", root / name)
    clip = root / "clip"
    height = true_stature(clip)
    if true_height:
        fit_opts = [*fit_opts, "--height", f"{height:.4f}"]
    checked(pipeline.fit(work, stage_options("fit", fit_opts), force=True))
    stature_error_cm = 100.0 * (fitted_stature(work) - height)
    scored = pipeline.EvalOptions(gt=clip, in_image_only=True)
    groups = pipeline.evaluate(work, scored).scores["groups"]
    out = {"fit": groups["body"]}
    out["butterworth"] = butterworth_eval(work, clip)["groups"]["body"]
    if refine_opts is not None:
        checked(pipeline.refine(work, stage_options("refine", refine_opts), force=True))
        refined = pipeline.EvalOptions(gt=clip, stage="refine", in_image_only=True)
        out["refine"] = pipeline.evaluate(work, refined).scores["groups"]["body"]
    scores = {stage: {m: _round(r.get(m)) for m in METRICS} for stage, r in out.items()}
    scores["fit"]["stature_error_cm"] = _round(stature_error_cm)
    for group, metrics in PART_METRICS.items():
        for m in metrics:
            scores["fit"][f"{group}_{m}"] = _round(groups.get(group, {}).get(m))
    return scores


def _round(value: float | None) -> float | None:
    """A metric to 0.1 mm; None where eval has none (e.g. no frame scored)."""
    return None if value is None else round(float(value), 1)


def score(
    folder: Path,
    name: str,
    fit_opts: list[str],
    refine_opts: list[str] | None,
    true_height: bool = False,
) -> dict:
    roots = sorted(p.parent for p in folder.glob("*/done"))
    if not roots:
        raise SystemExit(f"{folder}: no prepared sequences (run `prepare --out {folder}`)")
    results = {}
    for root in roots:
        print(f"{root.name}: {name} ...", file=sys.stderr, flush=True)
        results[root.name] = score_one(root, name, fit_opts, refine_opts, true_height)
    stages = list(next(iter(results.values())))
    rows = [f"| sequence | {' | '.join(stages)} |", "|---|" + "---|" * len(stages)]

    def cell(r: dict) -> str:
        return " / ".join("-" if r[m] is None else f"{r[m]:.0f}" for m in METRICS)

    def avg(values: list) -> float | None:
        got = [v for v in values if v is not None]
        return _round(mean(got)) if got else None

    for seq, r in results.items():
        rows.append(f"| {seq} | " + " | ".join(cell(r[s]) for s in stages) + " |")
    means = {s: {m: avg([r[s][m] for r in results.values()]) for m in METRICS} for s in stages}
    rows.append("| **mean** | " + " | ".join(cell(means[s]) for s in stages) + " |")
    errors = [abs(r["fit"]["stature_error_cm"]) for r in results.values()]
    means["fit"]["stature_abs_error_cm"] = _round(mean(errors))
    parts = [f"{g}_{m}" for g, ms in PART_METRICS.items() for m in ms]
    for key in parts:
        means["fit"][key] = avg([r["fit"].get(key) for r in results.values()])
    height = "; --height = the true stature" if true_height else ""
    print(f"\n{name}: fit {' '.join(fit_opts)}{height}; body MPJPE / PA-MPJPE / root / accel (mm)")
    print("\n".join(rows))
    print(f"fitted stature: mean |error| {means['fit']['stature_abs_error_cm']:.1f} cm")
    print("fit, other groups (mm): " + ", ".join(f"{k} {means['fit'][k]}" for k in parts))
    doc = {
        "fit_options": fit_opts,
        "true_height": true_height,
        "refine_options": refine_opts,
        "sequences": results,
    }
    (folder / f"{name}.json").write_text(json.dumps({**doc, "mean": means}, indent=1))
    return means


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1 :]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("prepare", help="render and detect the validation sequences")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "cmu-mocap")
    s = sub.add_parser("score", help="fit (and refine) under options and score")
    s.add_argument("folder", type=Path)
    s.add_argument("--name", required=True, help="a name for this configuration")
    s.add_argument("--refine", action="store_true", help="also refine and score it")
    s.add_argument("--refine-options", default="", help="options for refine, one string")
    s.add_argument(
        "--true-height", action="store_true", help="fit with --height = each true stature"
    )
    args = ap.parse_args(argv)
    if args.command == "prepare":
        prepare(args.data, args.out)
    else:
        refine = shlex.split(args.refine_options) if args.refine else None
        score(args.folder, args.name, extra, refine, args.true_height)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
