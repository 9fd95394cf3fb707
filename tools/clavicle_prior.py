"""The clavicles' rest rotation in real motion: the mean over CMU TRAINING-subject retargets.

The learned pose prior (tools/train_pose_prior.py) leaves the clavicles out: they are rigid in
every CMU take. Rigid, but not at the model's rest pose: retargeted onto the default body
model (``monocap.mocap.retarget``) they sit turned by about 40 degrees, which narrows the
posed shoulders by 13-15 % against the rest pose, while the anatomical prior that keeps them
centres them at zero (docs/fit.md, "Scale"). This tool retargets a few frames of the first
clip of every training subject (never validation or test) and writes the mean rotation of
``clavicle.L`` (``clavicle.R`` mirrored onto it and averaged) with its spread and provenance
to ``src/monocap/data/clavicle_prior.json``, which ``monocap.fit.pose_prior`` reads::

    python tools/clavicle_prior.py ../shared/data/cmu-mocap --frames 6

Deterministic: the clips, frames and the retargeting are all fixed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from monocap.body import load_body_model
from monocap.io.npz import write_json_atomic
from monocap.mocap.cmu import clip_names, load_clip, subject_file
from monocap.mocap.retarget import retarget_clip
from monocap.mocap.split import Split, split_of

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "src" / "monocap" / "data" / "clavicle_prior.json"
# Mirroring left <-> right (x -> -x) maps an axis-angle vector (x, y, z) to (x, -y, -z).
MIRROR = np.array([1.0, -1.0, -1.0])


def training_subjects(data: Path) -> list[str]:
    subjects = sorted(p.stem for p in data.glob("[0-9]*.npz"))
    return [s for s in subjects if split_of(s) is Split.TRAIN]


def clavicle_rotations(data: Path, subject: str, frames: int) -> np.ndarray:
    """(n, 3) axis-angle of clavicle.L and mirrored clavicle.R over ``frames`` consecutive
    frames in the middle of the subject's first clip, clean frames only (retarget's glitch
    flags 0; consecutive, as the glitch tests compare neighbouring frames)."""
    model = load_body_model()
    name = clip_names(subject_file(data, subject))[0]
    clip = load_clip(data, name)
    start = max(0, (len(clip.positions) - frames) // 2)
    pick = slice(start, start + frames)
    seg = dataclasses.replace(clip, positions=clip.positions[pick], rotations=clip.rotations[pick])
    res = retarget_clip(model, seg)
    names = list(model.joint_names)
    theta = np.asarray(res.theta, np.float64)[np.asarray(res.flags) == 0]
    left = theta[:, names.index("clavicle.L")]
    right = theta[:, names.index("clavicle.R")] * MIRROR
    return np.concatenate([left, right])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data", type=Path, help="the CMU folder (NNN.npz per subject)")
    ap.add_argument(
        "--frames", type=int, default=6, help="consecutive frames of each subject's first clip"
    )
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    subjects = training_subjects(args.data)
    if not subjects:
        raise SystemExit(f"{args.data}: no training subject files")
    rots = []
    for s in subjects:
        rots.append(clavicle_rotations(args.data, s, args.frames))
        got = rots[-1].mean(axis=0).round(3) if len(rots[-1]) else "no clean frame"
        print(f"{s}: {got}", file=sys.stderr, flush=True)
    allr = np.concatenate(rots)
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=False
    ).stdout.strip()
    doc = {
        "joint": "clavicle.L",
        "mirrored": "clavicle.R",
        "mean_axis_angle": [round(float(v), 4) for v in allr.mean(axis=0)],
        "std_axis_angle": [round(float(v), 4) for v in allr.std(axis=0)],
        "samples": len(allr),
        "frames": len(allr) // 2,
        "subjects": [s for s, r in zip(subjects, rots, strict=True) if len(r)],
        "subjects_without_clean_frames": [
            s for s, r in zip(subjects, rots, strict=True) if not len(r)
        ],
        "training_data": "CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), "
        "TRAIN subjects of monocap.mocap.split, retargeted by monocap.mocap.retarget",
        "command": "python tools/clavicle_prior.py DATA --frames " + str(args.frames),
        "commit": commit,
    }
    write_json_atomic(args.out, doc)
    print(json.dumps({k: doc[k] for k in ("mean_axis_angle", "std_axis_angle", "samples")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
