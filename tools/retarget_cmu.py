"""Retarget CMU clips onto the body model: one ``OUT/<clip>.npz`` each (docs/format.md).

Usage::

    python tools/retarget_cmu.py DATA_DIR --out build/cmu-retarget --split train --step 3
    python tools/retarget_cmu.py DATA_DIR --out build/cmu-retarget --clips 02_01 16_15

``DATA_DIR`` is the CMU folder (``NNN.npz`` per subject, see the data README). One shape per
subject is fitted on the subject's first clip and reused for its other clips. Clips already
in OUT (complete files: they are written atomically) are skipped, so a killed run resumes.
At the end ``OUT/summary-<split>.json`` gets the per-joint error over the clean frames of
every clip in OUT of that selection, the glitch counts and the speed of this run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from monocap.body import load_body_model
from monocap.errors import MonocapError
from monocap.io.npz import write_json_atomic
from monocap.mocap import glitches
from monocap.mocap.cmu import CMU_JOINTS, clip_names, load_clip, parse_clip_name
from monocap.mocap.retarget import clip_flags, load_retargeted, retarget_clip, save_retargeted
from monocap.mocap.split import Split, split_of

log = logging.getLogger("retarget_cmu")


def selected_clips(data: Path, split: str | None, clips: list[str] | None) -> list[str]:
    """Clip names to do: the listed ones, or every clip of the split's subjects."""
    if clips:
        return [parse_clip_name(c)[1] for c in clips]
    wanted = Split(split or "train")
    names = []
    for path in sorted(data.glob("[0-9][0-9][0-9].npz")):
        if split_of(path.stem) is wanted:
            names += clip_names(path)
    return names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data", type=Path, help="the CMU folder (NNN.npz per subject)")
    ap.add_argument("--out", type=Path, required=True, help="folder for the clips")
    ap.add_argument("--split", choices=[s.value for s in Split], default=None)
    ap.add_argument("--step", type=int, default=1, help="retarget every N-th frame")
    ap.add_argument("--clips", nargs="*", help="clip names (e.g. 02_01) instead of a split")
    ap.add_argument("--min-frames", type=int, default=2, help="skip shorter clips")
    ap.add_argument(
        "--reflag",
        action="store_true",
        help="recompute the glitch flags of clips already in OUT (no retargeting)",
    )
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.step < 1:
        print("retarget_cmu: --step must be at least 1", file=sys.stderr)
        return 2
    try:
        names = selected_clips(args.data, args.split, args.clips)
    except (OSError, ValueError, MonocapError) as err:
        print(f"retarget_cmu: {err}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    model = load_body_model()
    shapes: dict[str, np.ndarray] = {}
    done = frames = 0
    started = time.perf_counter()
    for name in names:
        path = args.out / f"{name}.npz"
        subject = parse_clip_name(name)[0]
        if path.exists():
            old = load_retargeted(path)
            shapes.setdefault(subject, old.phi)
            if args.reflag:
                clip = load_clip(args.data, name)
                flags = clip_flags(clip, old.frames, old.joint_error_mm)
                save_retargeted(path, dataclasses.replace(old, flags=flags))
            continue
        try:
            clip = load_clip(args.data, name)
        except MonocapError as err:
            print(f"retarget_cmu: {err}", file=sys.stderr)
            return 2
        if len(clip.positions) < args.min_frames:
            log.info("%s: %d frames, skipped", name, len(clip.positions))
            continue
        rc = retarget_clip(model, clip, phi=shapes.get(subject), step=args.step)
        shapes.setdefault(subject, rc.phi)
        save_retargeted(path, rc)
        done += 1
        frames += rc.n_frames
        log.info(
            "%s: %d frames, %d clean, mean limb error %.1f mm",
            name,
            rc.n_frames,
            int(rc.valid.sum()),
            float(np.nanmean(rc.mean_joint_error_mm())) if rc.valid.any() else float("nan"),
        )
    seconds = time.perf_counter() - started
    summarise(args, names, done, frames, seconds)
    return 0


def summarise(args, names: list[str], done: int, frames: int, seconds: float) -> None:
    """Write OUT/summary-<selection>.json over every clip of the selection present in OUT."""
    errs, flags = [], []
    for name in names:
        path = args.out / f"{name}.npz"
        if path.exists():
            rc = load_retargeted(path)
            errs.append(rc.joint_error_mm[rc.valid])
            flags.append(rc.flags)
    if not errs:
        return
    err = np.concatenate(errs)
    fl = np.concatenate(flags)
    matched = ~np.all(np.isnan(err), axis=0) if len(err) else np.zeros(len(CMU_JOINTS), bool)
    per_joint = {
        j: (round(float(np.mean(err[:, i])), 1) if matched[i] and len(err) else None)
        for i, j in enumerate(CMU_JOINTS)
    }
    summary = {
        "selection": args.split or "clips",
        "step": args.step,
        "clips": len(errs),
        "frames": int(len(fl)),
        "clean_frames": int(np.count_nonzero(fl == 0)),
        "glitch_frames": glitches.describe(fl),
        "mean_error_mm": per_joint,
        "p95_error_mm": {
            j: (round(float(np.percentile(err[:, i], 95)), 1) if matched[i] and len(err) else None)
            for i, j in enumerate(CMU_JOINTS)
        },
        "this_run": {
            "clips": done,
            "frames": frames,
            "seconds": round(seconds, 1),
            "ms_per_frame": round(1000 * seconds / frames, 2) if frames else None,
        },
    }
    tag = args.split or "clips"
    write_json_atomic(args.out / f"summary-{tag}.json", summary)
    log.info("summary: %s", json.dumps(summary["this_run"]))


if __name__ == "__main__":
    sys.exit(main())
