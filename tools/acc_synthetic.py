"""Sequences with exact ground truth for tools/accuracy.py: ``monocap synth`` renders a
motion, and the whole pipeline is scored against it.

For each sequence, through the library API (:mod:`monocap.pipeline`) under these
commands, which write the same files::

    monocap synth SEQ --seed S --motion M --view V --framing FR --frames N [--size WxH]
    monocap detect SEQ/frames --out WORK --intrinsics SEQ/camera.json --fps FPS
    monocap fit WORK
    monocap eval WORK --gt SEQ                      (fit, before refine)
    monocap refine WORK
    monocap eval WORK --gt SEQ --stage refine      (after refine)

plus fit's keypoints through the Butterworth baseline, scored the same way, and (procedural
sequences only) a diagnostic fit given the true shape. The procedural sequences
(:data:`PROCEDURAL`) are the project's own motions; the unseen ones (tools/acc_unseen.py)
are CMU test-subject clips retargeted onto the body model.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from acc_common import Cache, checked

from monocap import pipeline


@dataclass(frozen=True)
class Sequence:
    """One synthetic sequence: ``motion`` a procedural name or a retargeted clip's .npz."""

    name: str
    seed: int
    motion: str
    view: str
    framing: str = "full"
    size: str = "640x360"
    frames: int = 30
    fps: float = 30.0
    travel: str = "keep"


PROCEDURAL: tuple[Sequence, ...] = (
    Sequence("gesture-front", 1, "gesture", "front"),
    Sequence("walk-side", 2, "walk", "side"),
    Sequence("turn-three-quarter", 3, "turn", "three-quarter"),
    Sequence("gesture-back", 4, "gesture", "back"),
    Sequence("face-upper", 5, "face", "front", "upper"),
    Sequence("gesture-upper", 6, "gesture", "front", "upper"),
)


def butterworth_eval(work: Path, clip: Path) -> dict:
    """fit's keypoints through :func:`monocap.refine.baseline.butterworth`, scored like a
    stage (the baseline refine must beat)."""
    from monocap.evaluate.groundtruth import load_ground_truth
    from monocap.evaluate.predictions import load_predictions
    from monocap.evaluate.score import evaluate
    from monocap.evaluate.selfcheck_work import filtered
    from monocap.io.workdir import WorkDir

    truth = load_ground_truth(clip)
    meta = WorkDir(work).read_meta()
    pred = load_predictions(work, "fit", truth.frames)
    cam = np.array([meta.camera.fx, meta.camera.fy, meta.camera.cx, meta.camera.cy])
    return evaluate(truth, filtered(pred, cam, meta.fps), in_image_only=True).to_json()


def heights(gt_path: Path, shape_path: Path) -> dict:
    """Rest-pose height (m) of the true shape and of the shape fit estimated."""
    from monocap.body import load_body_model, rest_vertices

    model = load_body_model()
    out = {}
    for key, path in (("true", gt_path), ("fitted", shape_path)):
        if path.is_file():
            with np.load(path, allow_pickle=False) as d:
                v = rest_vertices(model, d["phi"].astype(np.float64))
            out[key] = float(v[:, 1].max() - v[:, 1].min())
    return out


def synth_and_detect(seq: Sequence, clip: Path, work: Path) -> dict[str, float]:
    """Render ``seq`` into ``clip`` and detect it into ``work`` as a user would (both
    redone); the seconds each took."""
    times = {}
    t0 = time.perf_counter()
    synth = pipeline.SynthOptions(
        frames=seq.frames,
        motion=seq.motion,
        seed=seq.seed,
        view=seq.view,
        framing=seq.framing,
        size=seq.size,
        fps=seq.fps,
        travel=seq.travel,
    )
    pipeline.synth(clip, synth, force=True)
    times["synth"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    detect_options = pipeline.DetectOptions(intrinsics=clip / "camera.json", fps=seq.fps)
    checked(pipeline.detect(clip / "frames", work, detect_options, force=True))
    times["detect"] = time.perf_counter() - t0
    return times


def run_sequence(seq: Sequence, root: Path, oracle: bool, given_height: bool = False) -> dict:
    """Synthesise, capture and score one sequence; its timings and eval.json contents."""
    clip, work = root / seq.name / "clip", root / seq.name / "work"
    times = synth_and_detect(seq, clip, work)
    t0 = time.perf_counter()
    checked(pipeline.fit(work, force=True))
    times["fit"] = time.perf_counter() - t0
    scored = pipeline.EvalOptions(gt=clip, in_image_only=True)
    out = {"fit": pipeline.evaluate(work, scored).scores}
    out["fit+butterworth"] = butterworth_eval(work, clip)
    t0 = time.perf_counter()
    checked(pipeline.refine(work, force=True))
    times["refine"] = time.perf_counter() - t0
    refined = dataclasses.replace(scored, stage=pipeline.EvalStage.refine)
    out["refine"] = pipeline.evaluate(work, refined).scores
    out["seconds"] = times
    out["height_m"] = heights(clip / "gt.npz", work / "fit" / "shape.npz")
    if oracle:
        # Diagnostic: the same detections fitted with the true shape (gt.npz has `phi`),
        # which tells the share of the error that is the sequence shape's.
        out["fit-true-shape"] = _fit_copy(
            root / seq.name / "work-true-shape",
            work,
            pipeline.FitOptions(shape=clip / "gt.npz"),
            scored,
        )
    if given_height:
        # What a user who knows the subject's height gets (`--height`): the same detections
        # fitted at the true stature.
        out["fit-true-height"] = _fit_copy(
            root / seq.name / "work-true-height",
            work,
            pipeline.FitOptions(height=true_stature(clip / "gt.npz")),
            scored,
        )
    return out


def true_stature(gt_path: Path) -> float:
    """The rendered person's stature (m, :func:`monocap.fit.stature.stature`) from gt.npz's
    shape."""
    from monocap.body import load_body_model
    from monocap.fit.stature import stature

    with np.load(gt_path, allow_pickle=False) as d:
        return float(stature(load_body_model(), d["phi"].astype(np.float64)))


def _fit_copy(dest: Path, work: Path, options, scored) -> dict:
    """Fit a copy of ``work``'s detections under ``options`` in ``dest``; its scores."""
    shutil.rmtree(dest, ignore_errors=True)
    dest.mkdir(parents=True)
    shutil.copy(work / "meta.json", dest / "meta.json")
    shutil.copytree(work / "detect", dest / "detect")
    checked(pipeline.fit(dest, options))
    return pipeline.evaluate(dest, scored).scores


def run_all(
    section: str,
    seqs: list[Sequence],
    root: Path,
    cache: Cache,
    oracle: bool,
    extra: dict,
    given_height: bool = False,
) -> dict[str, dict]:
    """Every sequence, from the cache where its inputs are unchanged; ``extra`` adds to
    each sequence's cache key (e.g. the motion file's digest)."""
    import sys

    results = {}
    for seq in seqs:
        spec = {**asdict(seq), "oracle": oracle, **extra.get(seq.name, {})}
        if given_height:
            spec["given_height"] = True
        hit = cache.get(section, seq.name, spec)
        if hit is None:
            print(f"{section}: {seq.name} ...", file=sys.stderr, flush=True)
            hit = run_sequence(seq, root / section, oracle, given_height)
            cache.put(section, seq.name, spec, hit)
        results[seq.name] = hit
    return results


def contact_sheet(root: Path, names: list[str], path: Path) -> None:
    """A JPEG of each clip's middle frame at 320 px wide, three to a row, for the doc."""
    import cv2

    tiles = []
    for name in names:
        frames = sorted((root / name / "clip" / "frames").glob("*.png"))
        if not frames:
            continue
        img = cv2.imread(str(frames[len(frames) // 2]))
        img = cv2.resize(img, (320, round(320 * img.shape[0] / img.shape[1])), cv2.INTER_AREA)
        cv2.putText(
            img, name, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(img)
    if not tiles:
        return
    while len(tiles) % 3:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i : i + 3]) for i in range(0, len(tiles), 3)]
    cv2.imwrite(str(path), np.vstack(rows), [cv2.IMWRITE_JPEG_QUALITY, 85])
