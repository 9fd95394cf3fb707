"""Training windows of the lifter from REAL detections: ``monocap synth`` renders of CMU
clips of the TRAIN subjects, detected by the default detector, against their exact truth.

The lifter trained on posed keypoints with a modelled noise loses in fit on side and
three-quarter views to the detector's real 2D errors (docs/lifter.md); these windows give
``tools/train_lifter.py --detected`` those errors themselves. Three steps, each resumable::

    python tools/lifter_detected.py plan CMU_DIR --out build/lifter-det --sequences 180
    python tools/lifter_detected.py render CMU_DIR --out build/lifter-det --max-minutes 35
    python tools/lifter_detected.py pack build/lifter-det              # -> detected.npz
    python tools/lifter_detected.py pack /work/wt/valset --out build/lifter-det/validation.npz

``plan`` picks (seeded, ``--seed``) ``--sequences`` segments of WINDOW frames among the TRAIN
subjects' takes (``monocap.mocap.split``; never a validation or test subject), by the motion
kinds of tools/acc_unseen.py (walk, run, reach, sit, jump: a random window of that kind of a
random subject, not the best one) and any clean upright window, and gives each a view (side
and three-quarter first: azimuth near 90 / 270 degrees in 35 %, near 40 / 320 in 35 %, front
15 %, back 15 %, jittered; ``--views`` other weights, ``--kinds`` another cycle of kinds), an
image size (640x360 or 1280x720), a framing (full, 1 in 7 upper body) and a camera travel;
``OUT/plan.json``. A second set beside the first takes another ``--seed`` and ``--out``; ``pack``
packs several folders into one file. ``plan --split test`` picks the segments among the TEST
subjects instead: a set only for a final measurement of a chosen network (``tools/eval_lifter.py
--detected``), never for training or choosing. ``render`` retargets each segment with the project's
LM (``monocap.mocap.retarget``, what every scored truth uses), renders it with ``monocap synth`` and
detects it with the default detector as tools/val_sequences.py ``prepare`` does (the frames are
deleted after detection; gt.npz and detect/ stay), skipping finished ones. ``pack`` reads every
finished sequence of a folder (``*/clip/gt.npz`` and ``*/work/detect``, so also a
tools/val_sequences.py folder) into one .npz: per frame the detected 2D of the lifter's K keypoints
(pixels, NaN where missing), their confidences with keypoints outside the image zeroed as fit does
(``monocap.fit.pof_source.mask_outside``), the frames fit finds left/right-swapped relabelled first
as fit does (``monocap.fit.swaps``; ``--no-relabel``: as detected; session 4's set was packed before
fit relabelled), the true 3D keypoints (camera axes, metres), the intrinsics, and the sequence
bounds. ``lifter_samples.Detected`` turns them into windows with the same normalisation as the
runtime.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

log = logging.getLogger("lifter_detected")

WINDOW = 36  # frames per sequence (1.5 s at the CMU rate), as the validation renders
FPS = 24.0  # the CMU rate: every frame of the segment is rendered
KINDS = ("walk", "run", "reach", "sit", "jump", "any")
TRAVEL = {"walk": ("pan", "remove", "keep"), "run": ("pan", "remove", "pan")}
SIZES = ("640x360", "640x360", "1280x720")
PACKED = ("uv", "conf", "truth", "intrinsics", "starts")


SPLITS = ("train", "test")  # validation subjects are tools/val_sequences.py's renders


def candidates(data: Path, split: str = "train") -> dict[str, list[tuple[str, int]]]:
    """Per kind, every ``(clip name, first frame)`` window of that kind among the subjects of
    ``split`` (TRAIN; TEST only for a measurement; tools/acc_unseen.py's motion statistics;
    ``any``: every clean upright one)."""
    from acc_unseen import score, window_features

    from monocap.mocap.cmu import clip_names, load_clip, subject_file
    from monocap.mocap.split import Split, split_of

    if split not in SPLITS:
        raise ValueError(f"split {split!r}: one of {SPLITS}")
    out: dict[str, list[tuple[str, int]]] = {k: [] for k in KINDS}
    for path in sorted(Path(data).glob("[0-9]*.npz")):
        subject = path.stem
        if split_of(subject) is not Split(split):
            continue
        for name in clip_names(subject_file(data, subject)):
            feats = window_features(load_clip(data, name).positions)
            if not feats:
                continue
            for kind in KINDS[:-1]:
                ok = np.isfinite(score(kind, feats))
                out[kind] += [(name, int(s)) for s in feats["start"][ok]]
            ok = feats["upright"] & feats["clean"]
            out["any"] += [(name, int(s)) for s in feats["start"][ok]]
    return out


VIEWS = (0.35, 0.35, 0.15, 0.15)  # side, three-quarter, front, back: side views first


def view_angle(rng: np.random.Generator, weights: tuple[float, ...] = VIEWS) -> float:
    """An azimuth (degrees, monocap synth's ``--view``), its base view drawn with ``weights``
    (side, three-quarter, front, back; summing to 1)."""
    r = rng.random()
    edges = np.cumsum(weights)
    base = (90.0, 40.0, 0.0, 180.0)[min(int(np.searchsorted(edges, r, side="right")), 3)]
    angle = base + rng.normal(0.0, 12.0)
    if rng.random() < 0.5:
        angle = -angle  # the other side
    return round(float(angle % 360.0), 1)


def make_plan(
    data: Path,
    n: int,
    seed: int,
    kinds: tuple[str, ...] = KINDS,
    views: tuple[float, ...] = VIEWS,
    split: str = "train",
) -> list[dict]:
    """``n`` sequences (see the module docstring), seeded; the i-th of kind ``kinds[i % len]``,
    its view drawn with ``views`` (:func:`view_angle`), its clip of a ``split`` subject. A seed
    other than 0 also moves the renders' own seeds, so a second set beside the first renders
    other bodies and scenes."""
    cands = candidates(data, split)
    rng = np.random.default_rng([seed, 13])
    plan = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        pool = cands[kind] or cands["any"]
        name, start = pool[int(rng.integers(len(pool)))]
        travel = TRAVEL.get(kind, ("keep",))
        plan.append(
            {
                "label": f"{i:04d}-{kind}-{name}-{start}",
                "kind": kind,
                "clip": name,
                "start": start,
                "view": f"{view_angle(rng, views):g}",
                "size": SIZES[int(rng.integers(len(SIZES)))],
                "framing": "upper" if rng.random() < 1 / 7 else "full",
                "travel": travel[int(rng.integers(len(travel)))],
                "seed": int(1000 + i + 100_000 * seed),
                "split": split,
            }
        )
    return plan


def retarget_split_segment(
    data: Path, name: str, start: int, out: Path, split: str = "train"
) -> None:
    """acc_unseen's segment retarget, refused for any clip that is not a subject's of
    ``split`` (one of SPLITS: never a VALIDATION subject's)."""
    from acc_unseen import retarget_segment

    from monocap.mocap.cmu import parse_clip_name
    from monocap.mocap.split import Split, split_of

    subject, _ = parse_clip_name(name)
    if split not in SPLITS or split_of(subject) is not Split(split):
        raise SystemExit(f"{name}: not a {split.upper()} subject's clip")
    retarget_segment(data, name, start, out)


def render(data: Path, out: Path, max_minutes: float) -> int:
    """Retarget, render and detect every planned sequence not yet done; how many are done."""
    from acc_synthetic import Sequence, synth_and_detect

    plan = json.loads((out / "plan.json").read_text())
    t0 = time.perf_counter()
    frames = 0
    for item in plan:
        root = out / item["label"]
        if (root / "done").is_file():
            continue
        if (time.perf_counter() - t0) / 60 > max_minutes:
            log.info("stopping: past --max-minutes")
            break
        motion = root / "motion.npz"
        if not motion.is_file():
            # Plans written before the split was recorded are TRAIN plans.
            retarget_split_segment(
                data, item["clip"], item["start"], motion, item.get("split", "train")
            )
        seq = Sequence(
            name=item["label"],
            seed=item["seed"],
            motion=str(motion),
            view=item["view"],
            framing=item["framing"],
            size=item["size"],
            frames=WINDOW,
            fps=FPS,
            travel=item["travel"],
        )
        synth_and_detect(seq, root / "clip", root / "work")
        shutil.rmtree(root / "clip" / "frames", ignore_errors=True)  # gt.npz and detect/ stay
        (root / "done").write_text(json.dumps(item))
        frames += WINDOW
        minutes = (time.perf_counter() - t0) / 60
        log.info("%s: %d frames in %.1f min (%.0f / min)", root.name, frames, minutes,
                 frames / max(minutes, 1e-6))  # fmt: skip
    return sum((out / item["label"] / "done").is_file() for item in plan)


def as_fit_reads(
    uv: np.ndarray, conf: np.ndarray, size: tuple[int, int], relabel: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sequence's detections as fit hands them to the lifter: ``uv (F, K, 2)`` px and
    ``conf (F, K)`` (lifter order, every frame of a 36-frame selection) with the frames
    :func:`monocap.fit.swaps.swap_states` finds left/right-swapped relabelled (``relabel``),
    then the keypoints outside the image ``size (W, H)`` zeroed; and the ``(F,) bool``
    relabelled frames."""
    from monocap.fit import swaps
    from monocap.fit.pof_source import mask_outside

    states = swaps.swap_states(uv, conf) if relabel else np.zeros(len(uv), dtype=bool)
    mir_uv, mir_conf = swaps.mirror_rows(uv, conf)
    uv = np.where(states[:, None, None], mir_uv, uv)
    conf = np.where(states[:, None], mir_conf, conf)
    return uv, mask_outside(uv, conf, size), states


def load_sequence(root: Path, relabel: bool = True) -> dict[str, np.ndarray]:
    """One finished sequence: detected ``uv (F, K, 2)`` px and ``conf (F, K)`` as fit reads
    them (:func:`as_fit_reads`), ``truth (F, K, 3)`` camera axes metres, ``intrinsics (4,)``
    fx fy cx cy, ``relabelled (F,)``."""
    from lifter_renders import load

    s = load(root)
    cam = s["camera"]
    uv, conf, states = as_fit_reads(s["det_uv"], s["det_conf"], s["size"], relabel)
    return {
        "uv": uv.astype(np.float32),
        "conf": conf.astype(np.float32),
        "truth": s["true_3d"].astype(np.float32),
        "intrinsics": np.array(cam[:4], np.float64),
        "relabelled": states,
    }


def pack(folders: list[Path], out: Path, relabel: bool = True) -> dict:
    """Every finished sequence under each of ``folders`` into ``out`` (.npz, PACKED arrays
    and ``relabelled``, the frames fit relabels; ``relabel`` False: none)."""
    roots = []
    for folder in folders:
        found = sorted(p.parent for p in Path(folder).glob("*/done"))
        if not found:
            raise SystemExit(f"{folder}: no finished sequences (*/done)")
        roots += found
    seqs = [load_sequence(r, relabel) for r in roots]
    lengths = [len(s["uv"]) for s in seqs]
    arrays = {
        "uv": np.concatenate([s["uv"] for s in seqs]),
        "conf": np.concatenate([s["conf"] for s in seqs]),
        "truth": np.concatenate([s["truth"] for s in seqs]),
        "intrinsics": np.stack([s["intrinsics"] for s in seqs]),
        "starts": np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        "relabelled": np.concatenate([s["relabelled"] for s in seqs]),
        "labels": np.array([r.name for r in roots]),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(out)
    where = str(folders[0]) if len(folders) == 1 else [str(f) for f in folders]
    info = {
        "folder": where,
        "sequences": len(roots),
        "frames": int(sum(lengths)),
        "relabelled_frames": int(arrays["relabelled"].sum()) if relabel else None,
    }
    out.with_suffix(".json").write_text(json.dumps(info, indent=1) + "\n")
    return info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="pick the segments (TRAIN subjects), views and sizes")
    p.add_argument("data", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--sequences", type=int, default=180)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--kinds", default=",".join(KINDS), help=f"cycled, of {','.join(KINDS)}")
    p.add_argument("--views", default=",".join(map(str, VIEWS)), help="side,3/4,front,back weights")
    p.add_argument(
        "--split", choices=SPLITS, default="train", help="test: a set for a final measurement"
    )
    r = sub.add_parser("render", help="retarget, render and detect the planned sequences")
    r.add_argument("data", type=Path)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--max-minutes", type=float, default=35.0, help="stop after this")
    k = sub.add_parser("pack", help="finished sequences into one .npz")
    k.add_argument("folder", type=Path, nargs="+", help="one or more, packed together")
    k.add_argument("--out", type=Path, default=None, help="default FOLDER/detected.npz")
    k.add_argument("--no-relabel", action="store_true", help="keep the detector's left/right swaps")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.command == "plan":
        kinds = tuple(args.kinds.split(","))
        if not kinds or not set(kinds) <= set(KINDS):
            raise SystemExit(f"--kinds: each of {','.join(KINDS)}")
        try:
            views = tuple(float(v) for v in args.views.split(","))
        except ValueError as err:
            raise SystemExit(f"--views: four numbers ({err})") from err
        if len(views) != 4 or min(views) < 0 or abs(sum(views) - 1) > 1e-6:
            raise SystemExit("--views: four weights >= 0 summing to 1")
        args.out.mkdir(parents=True, exist_ok=True)
        plan = make_plan(args.data, args.sequences, args.seed, kinds, views, args.split)
        (args.out / "plan.json").write_text(json.dumps(plan, indent=1) + "\n")
        log.info("%d sequences planned", len(plan))
    elif args.command == "render":
        done = render(args.data, args.out, args.max_minutes)
        log.info("%d sequences done", done)
    else:
        if args.out is None and len(args.folder) > 1:
            raise SystemExit("pack: --out is needed with several folders")
        out = args.out or args.folder[0] / "detected.npz"
        info = pack(args.folder, out, relabel=not args.no_relabel)
        log.info(
            "packed %d sequences, %d frames (%s relabelled as fit does)",
            info["sequences"],
            info["frames"],
            info["relabelled_frames"],
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
