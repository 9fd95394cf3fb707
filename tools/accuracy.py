"""Generate docs/accuracy.md: the whole pipeline scored on synthetic sequences.

For each sequence of :data:`SEQUENCES` (seeds, motions, viewpoints, a back view and
upper-body framings) this runs, as a user would::

    monocap synth SEQ --seed S --motion M --view V --framing FR --frames N
    monocap detect SEQ/frames --out WORK --intrinsics SEQ/camera.json --fps 30
    monocap fit WORK
    monocap eval WORK --gt SEQ                      (fit, before refine)
    monocap refine WORK
    monocap eval WORK --gt SEQ --stage refine      (after refine)

and writes the scores as Markdown tables. It takes minutes (detect and fit dominate), so it
is not part of ``make test``: run ``make accuracy`` or ``python tools/accuracy.py``
(``--help`` for options).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GROUPS = ("body", "hands", "feet", "face")


@dataclass(frozen=True)
class Sequence:
    name: str
    seed: int
    motion: str
    view: str
    framing: str


SEQUENCES: tuple[Sequence, ...] = (
    Sequence("gesture-front", 1, "gesture", "front", "full"),
    Sequence("walk-side", 2, "walk", "side", "full"),
    Sequence("turn-three-quarter", 3, "turn", "three-quarter", "full"),
    Sequence("gesture-back", 4, "gesture", "back", "full"),
    Sequence("face-upper", 5, "face", "front", "upper"),
    Sequence("gesture-upper", 6, "gesture", "front", "upper"),
)


def monocap(*args: str) -> None:
    """Run one monocap command, as a user would, failing loudly."""
    cmd = [sys.executable, "-m", "monocap.cli.app", *args]
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({res.returncode}):\n{res.stderr[-2000:]}")


def butterworth_eval(work: Path, clip: Path) -> dict:
    """fit's keypoints through the 6 Hz Butterworth baseline refine is measured against
    (:func:`monocap.refine.baseline.butterworth`, zero-phase, 4th order), scored like a
    stage in the same run: what ``monocap eval WORK --gt CLIP --in-image-only`` gives."""
    import numpy as np

    from monocap.evaluate.groundtruth import load_ground_truth
    from monocap.evaluate.predictions import load_predictions
    from monocap.evaluate.score import evaluate
    from monocap.evaluate.selfcheck_work import filtered
    from monocap.io.workdir import WorkDir

    meta = WorkDir(work).read_meta()
    truth = load_ground_truth(clip)
    cam = np.array([meta.camera.fx, meta.camera.fy, meta.camera.cx, meta.camera.cy])
    pred = filtered(load_predictions(work, "fit", truth.frames), cam, meta.fps)
    return evaluate(truth, pred, in_image_only=True).to_json()


def run_sequence(seq: Sequence, root: Path, frames: int, refine: bool, oracle: bool) -> dict:
    """Synthesise, capture and score one sequence; returns its timings and eval.json files."""
    clip, work = root / seq.name / "clip", root / seq.name / "work"
    times = {}
    t0 = time.perf_counter()
    monocap(
        "synth",
        str(clip),
        "--frames",
        str(frames),
        "--seed",
        str(seq.seed),
        "--motion",
        seq.motion,
        "--view",
        seq.view,
        "--framing",
        seq.framing,
        "--force",
    )
    times["synth"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    monocap(
        "detect",
        str(clip / "frames"),
        "--out",
        str(work),
        "--intrinsics",
        str(clip / "camera.json"),
        "--fps",
        "30",
        "--force",
        "-q",
    )
    times["detect"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    monocap("fit", str(work), "--force", "-q")
    times["fit"] = time.perf_counter() - t0
    monocap("eval", str(work), "--gt", str(clip), "--in-image-only", "-q")
    out = {"fit": json.loads((work / "eval.json").read_text())}
    out["fit+butterworth"] = butterworth_eval(work, clip)
    if refine:
        t0 = time.perf_counter()
        monocap("refine", str(work), "--force", "-q")
        times["refine"] = time.perf_counter() - t0
        monocap("eval", str(work), "--gt", str(clip), "--stage", "refine", "--in-image-only", "-q")
        out["refine"] = json.loads((work / "eval-refine.json").read_text())
    out["seconds"] = times
    out["height_m"] = heights(clip / "gt.npz", work / "fit" / "shape.npz")
    if oracle:
        # Diagnostic: the same detections fitted with the true shape (gt.npz has `phi`),
        # which tells the share of the error that is the sequence shape's.
        known = root / seq.name / "work-true-shape"
        shutil.rmtree(known, ignore_errors=True)
        known.mkdir(parents=True)
        shutil.copy(work / "meta.json", known / "meta.json")
        shutil.copytree(work / "detect", known / "detect")
        monocap("fit", str(known), "--shape", str(clip / "gt.npz"), "-q")
        monocap("eval", str(known), "--gt", str(clip), "--in-image-only", "-q")
        out["fit-true-shape"] = json.loads((known / "eval.json").read_text())
    return out


def contact_sheet(root: Path, names: list[str], path: Path) -> None:
    """A JPEG of each clip's middle frame at half size, three to a row, for the doc."""
    import cv2
    import numpy as np

    tiles = []
    for name in names:
        frames = sorted((root / name / "clip" / "frames").glob("*.png"))
        img = cv2.imread(str(frames[len(frames) // 2]))
        img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
        cv2.putText(
            img, name, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(img)
    while len(tiles) % 3:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i : i + 3]) for i in range(0, len(tiles), 3)]
    cv2.imwrite(str(path), np.vstack(rows), [cv2.IMWRITE_JPEG_QUALITY, 85])


def mean_height() -> float:
    """Rest height (m) of the default model's mean shape."""
    import numpy as np

    from monocap.body import load_body_model, rest_vertices

    model = load_body_model()
    v = rest_vertices(model, np.zeros(model.n_shape))
    return float(v[:, 1].max() - v[:, 1].min())


def heights(gt_path: Path, shape_path: Path) -> dict:
    """Rest-pose height (m) of the true shape and of the shape fit estimated."""
    import numpy as np

    from monocap.body import load_body_model, rest_vertices

    model = load_body_model()
    out = {}
    for key, path in (("true", gt_path), ("fitted", shape_path)):
        if path.is_file():
            with np.load(path, allow_pickle=False) as d:
                v = rest_vertices(model, d["phi"].astype(np.float64))
            out[key] = float(v[:, 1].max() - v[:, 1].min())
    return out


def _f(v, digits: int = 1, percent: bool = False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.0f}%" if percent else f"{v:.{digits}f}"


def _mean(values: list) -> float | None:
    vals = [v for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


def summary(results: dict[str, dict]) -> list[str]:
    """A few sentences computed from the results: what dominates the error."""
    fit = [r["fit"]["groups"]["body"] for r in results.values()]
    lines = ["", "## Summary", ""]
    mp, pa = _mean([g["mpjpe_mm"] for g in fit]), _mean([g["pa_mpjpe_mm"] for g in fit])
    lines.append(f"- Body, before refine: MPJPE {_f(mp)} mm, PA-MPJPE {_f(pa)} mm on average.")
    ref = [r["refine"]["groups"]["body"] for r in results.values() if "refine" in r]
    if ref:
        acc_f = _mean([g["accel_error_mm"] for g in fit])
        acc_r = _mean([g["accel_error_mm"] for g in ref])
        lines.append(
            f"- Refine changes body MPJPE to {_f(_mean([g['mpjpe_mm'] for g in ref]))}"
            f" mm and the acceleration error from {_f(acc_f, 2)} to {_f(acc_r, 2)} "
            "mm/frame² (temporal smoothness is what it is for)."
        )
    dh = [
        r["height_m"]["fitted"] - r["height_m"]["true"]
        for r in results.values()
        if {"fitted", "true"} <= set(r.get("height_m", {}))
    ]
    if dh:
        taller = sum(d > 0.05 for d in dh)
        root = _mean([g["root_error_mm"] for g in fit])
        lines.append(
            f"- Scale: fit's sequence shape is more than 5 cm taller than the true one "
            f"in {taller} of {len(dh)} sequences (mean {_f(_mean(dh), 2)} m), and the "
            f"person is placed {_f(root, 0)} mm from the true position on average; "
            "a monocular fit cannot tell a big far person from a small near one, "
            f"only its shape prior (mean shape: {_f(mean_height(), 2)} m tall) can, so "
            "fitted heights beyond that point at fit's shape estimation. Root-aligned "
            "MPJPE carries the scale error; PA-MPJPE removes it."
        )
    known = [
        r["fit-true-shape"]["groups"]["body"] for r in results.values() if "fit-true-shape" in r
    ]
    if known:
        lines.append(
            f"- Given the true shape, fit reaches body MPJPE "
            f"{_f(_mean([g['mpjpe_mm'] for g in known]))} mm, PA-MPJPE "
            f"{_f(_mean([g['pa_mpjpe_mm'] for g in known]))} mm, root "
            f"{_f(_mean([g['root_error_mm'] for g in known]), 0)} mm."
        )
    return lines


def document(results: dict[str, dict], frames: int, seconds: float) -> list[str]:
    """docs/accuracy.md as lines."""
    stages = [
        s
        for s in ("fit", "fit+butterworth", "refine", "fit-true-shape")
        if any(s in r for r in results.values())
    ]
    lines = [
        "# Accuracy on synthetic sequences",
        "",
        "Generated by `python tools/accuracy.py` (do not edit by hand): each sequence is made by",
        "`monocap synth`, captured by `monocap detect` and `monocap fit` (and `monocap refine`),",
        "and scored by `monocap eval` against its exact ground truth. Metrics are defined in",
        "[eval.md](eval.md): MPJPE after root alignment (mid-hip for body and feet, the wrist",
        "for each hand, the centroid for the face), PA-MPJPE after a per-frame similarity",
        "alignment, acceleration error, and 2D error of the fitted model's projection. Only",
        "keypoints inside the image are scored (`--in-image-only`): the upper-body framings",
        "show no legs, and nothing in them says where the legs were.",
        "",
        f"{len(results)} sequences of {frames} frames at 640x360, 30 fps; the known camera is",
        "passed to detect (`--intrinsics clip/camera.json`). Python "
        f"{platform.python_version()}, {platform.machine()}, run time {seconds / 60:.1f} min.",
        "",
        "![the middle frame of each sequence](accuracy_frames.jpg)",
        "",
        "| sequence | seed | motion | view | framing |",
        "|---|---|---|---|---|",
    ]
    for seq in SEQUENCES:
        if seq.name in results:
            lines.append(f"| {seq.name} | {seq.seed} | {seq.motion} | {seq.view} | {seq.framing} |")
    lines += summary(results)
    for stage in stages:
        title = {
            "fit": "before refine (fit)",
            "fit+butterworth": "fit through the 6 Hz Butterworth baseline",
            "refine": "after refine",
            "fit-true-shape": "fit given the true shape (diagnostic)",
        }[stage]
        lines += ["", f"## 3D error, {title}", ""]
        if stage == "fit-true-shape":
            lines += [
                "`monocap fit WORK --shape clip/gt.npz`: the same detections fitted with "
                "the true shape held fixed, i.e. what fit would reach with a perfect "
                "sequence-shape estimate.",
                "",
            ]
        lines += [
            "MPJPE / PA-MPJPE in mm; accel: acceleration error, mm/frame²; root: distance "
            "of the fitted mid-hip from the true one (no alignment), mm; height: true / "
            "fitted rest height of the shape, m.",
            "",
            "| sequence | frames fitted | body | hands | feet | face | body accel | root | "
            "height |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name, r in results.items():
            if stage not in r:
                continue
            e = r[stage]
            cells = [
                f"{_f(e['groups'][g]['mpjpe_mm'])} / {_f(e['groups'][g]['pa_mpjpe_mm'])}"
                for g in GROUPS
            ]
            hm = r.get("height_m", {})
            lines.append(
                f"| {name} | {e['stage_frames']}/{e['frames']} | "
                + " | ".join(cells)
                + f" | {_f(e['groups']['body']['accel_error_mm'], 2)} | "
                f"{_f(e['groups']['body']['root_error_mm'], 0)} | "
                f"{_f(hm.get('true'), 2)} / "
                f"{_f(hm.get('true' if stage == 'fit-true-shape' else 'fitted'), 2)} |"
            )
        mean = []
        for g in GROUPS:
            mp = _mean([r[stage]["groups"][g]["mpjpe_mm"] for r in results.values() if stage in r])
            pa = _mean(
                [r[stage]["groups"][g]["pa_mpjpe_mm"] for r in results.values() if stage in r]
            )
            mean.append(f"{_f(mp)} / {_f(pa)}")
        acc = _mean(
            [r[stage]["groups"]["body"]["accel_error_mm"] for r in results.values() if stage in r]
        )
        root = _mean(
            [r[stage]["groups"]["body"]["root_error_mm"] for r in results.values() if stage in r]
        )
        lines.append("| **mean** | | " + " | ".join(mean) + f" | {_f(acc, 2)} | {_f(root, 0)} | |")
    lines += [
        "",
        "## 2D and detection (fit)",
        "",
        "2D px: the fitted model's projection against the true keypoints (detect's own "
        "2D error in brackets); PCK of detect's keypoints; detected: in-image keypoints "
        "found with confidence >= 0.2 (in brackets: of those not hidden by the body).",
        "",
        "| sequence | person found | body 2D px | hands 2D px | face 2D px | body PCK | "
        "hands detected | face detected | feet detected |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        g = r["fit"]["groups"]
        px = [
            f"{_f(g[k]['error_2d_px'])} ({_f(g[k]['detect_error_px'])})"
            for k in ("body", "hands", "face")
        ]
        lines.append(
            f"| {name} | {_f(r['fit']['person_detected'], percent=True)} | "
            + " | ".join(px)
            + f" | {_f(g['body']['detect_pck'], percent=True)} | "
            + " | ".join(
                f"{_f(g[k]['detected'], percent=True)} "
                f"({_f(g[k].get('detected_visible'), percent=True)})"
                for k in ("hands", "face", "feet")
            )
            + " |"
        )
    lines += [
        "",
        "## Time per frame (seconds, this machine)",
        "",
        "| sequence | detect | fit | refine |",
        "|---|---|---|---|",
    ]
    for name, r in results.items():
        s = r["seconds"]
        lines.append(
            f"| {name} | {s['detect'] / frames:.2f} | {s['fit'] / frames:.2f} | "
            f"{s['refine'] / frames:.2f} |"
            if "refine" in s
            else f"| {name} | {s['detect'] / frames:.2f} | {s['fit'] / frames:.2f} | - |"
        )
    lines += [
        "",
        "## Reading these numbers",
        "",
        "- These are our own synthetic renders of our own body model: the fitted model is the",
        "  one that made the images, so shape and keypoint definitions match exactly, but the",
        "  detector (MediaPipe's networks) was trained on real people and sees an untextured-",
        "  looking mannequin. They say how the pipeline behaves, not how it does on real video.",
        "- Feet are found at most 67%: the default detector (BlazePose) has no small toe",
        "  (docs/detect.md). Faces seen from the side or behind are not found: MediaPipe's face",
        "  detector wants a frontal face (the visible-point rate shows what was there to find).",
        "- For context only: the paper reports MPJPE 58.3 mm on Human3.6M and 63.0 mm on",
        "  average on its Panoptic Studio test set. Those are different data, protocols and",
        "  networks; the numbers here are not comparable to them.",
        "- Score your own data with `monocap eval WORK --gt FILE` (COCO-WholeBody JSON for 2D, or",
        "  the joints npz of docs/eval.md for 3D).",
    ]
    return lines


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--work",
        type=Path,
        default=Path("/tmp/monocap-accuracy"),
        help="where to keep the clips and work directories",
    )
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--only", nargs="*", help="names of sequences to run (default all)")
    ap.add_argument("--no-refine", action="store_true", help="skip refine")
    ap.add_argument(
        "--no-true-shape", action="store_true", help="skip the diagnostic fit with the true shape"
    )
    ap.add_argument("--doc", type=Path, default=REPO / "docs" / "accuracy.md")
    ap.add_argument(
        "--from-results",
        type=Path,
        help="only rewrite the doc from a results.json of an earlier run",
    )
    args = ap.parse_args(argv)
    if args.from_results:
        saved = json.loads(args.from_results.read_text())
        lines = document(saved["results"], saved["frames"], saved["seconds"])
        args.doc.write_text("\n".join(lines) + "\n")
        return
    t0 = time.perf_counter()
    results = {}
    for seq in SEQUENCES:
        if args.only and seq.name not in args.only:
            continue
        print(f"{seq.name} ...", file=sys.stderr, flush=True)
        results[seq.name] = run_sequence(
            seq, args.work, args.frames, not args.no_refine, not args.no_true_shape
        )
    seconds = time.perf_counter() - t0
    saved = {"results": results, "frames": args.frames, "seconds": seconds}
    (args.work / "results.json").write_text(json.dumps(saved, indent=2))
    contact_sheet(args.work, list(results), args.doc.parent / "accuracy_frames.jpg")
    lines = document(results, args.frames, seconds)
    args.doc.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.doc}", file=sys.stderr)


if __name__ == "__main__":
    main()
