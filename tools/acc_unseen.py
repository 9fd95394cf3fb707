"""Unseen motions for tools/accuracy.py: CMU clips of the test subjects
(``monocap.mocap.split.TEST_SUBJECTS``), retargeted onto the body model and rendered by
``monocap synth --motion``, in several views and two image sizes.

Segments are chosen from the data by motion statistics, not by hand and not by how well
monocap does on them (:func:`pick_segments`): for each kind of motion, the 1.5 s window
of a test-subject clip that best matches a description in numbers (walking: upright, net
horizontal speed near 1.25 m/s; running: near 3 m/s; reaching: standing still with a hand
furthest from the hips; sitting or crouching: standing still with the hips lowest; jumping:
both ankles highest above the clip's floor, on the floor at the window's start and end).
Windows with a capture glitch (a joint moving more than 0.3 m in 1/24 s) are skipped.
Travelling motions are followed by a panning camera in side and three-quarter views and
played on the spot (``--travel remove``) in the back view, where a pan cannot keep the
person in the image.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
from acc_common import Cache
from acc_synthetic import Sequence

FPS = 24.0  # the CMU rate: every frame of the clip is rendered
WINDOW = 36  # frames (1.5 s)
STRIDE = 6
HIP, HEAD, L_HAND, R_HAND, L_FOOT, R_FOOT = 0, 4, 8, 12, 16, 20

# (kind, view, size, travel); every kind in two views, one of them at 1280x720.
PLAN: tuple[tuple[str, str, str, str], ...] = (
    ("walk", "side", "640x360", "pan"),
    ("walk", "back", "1280x720", "remove"),
    ("run", "side", "640x360", "pan"),
    ("run", "three-quarter", "640x360", "pan"),
    ("reach", "three-quarter", "640x360", "keep"),
    ("reach", "front", "1280x720", "keep"),
    ("sit", "front", "640x360", "keep"),
    ("sit", "side", "640x360", "keep"),
    ("jump", "front", "640x360", "keep"),
    ("jump", "three-quarter", "1280x720", "keep"),
)


def window_features(world: np.ndarray) -> dict[str, np.ndarray]:
    """Per window start ``(W,)``: features of ``world (F, 21, 3)`` metres, Y up."""
    n = len(world) - WINDOW + 1
    if n <= 0:
        return {}
    starts = np.arange(0, n, STRIDE)
    floor = np.percentile(world[:, [L_FOOT, R_FOOT], 1].min(axis=1), 10)
    step = np.linalg.norm(np.diff(world, axis=0), axis=-1).max(axis=1)  # (F-1,)
    keys = ("speed", "still", "reach", "hip", "lift", "ends", "upright", "clean")
    out = {k: [] for k in keys}
    for s in starts:
        w = world[s : s + WINDOW]
        root = w[:, HIP]
        travel = np.linalg.norm((root[-1] - root[0])[[0, 2]])
        out["speed"].append(travel * FPS / (WINDOW - 1))
        out["still"].append(np.ptp(root[:, [0, 2]], axis=0).max())
        hands = w[:, [L_HAND, R_HAND]] - root[:, None]
        out["reach"].append(np.linalg.norm(hands[..., [0, 2]], axis=-1).max())
        out["hip"].append(root[:, 1].min())
        low = w[:, [L_FOOT, R_FOOT], 1].min(axis=1) - floor  # (WINDOW,) lower ankle
        out["lift"].append(low.max())
        out["ends"].append(max(low[0], low[-1]))
        out["upright"].append(bool((w[:, HEAD, 1] > root[:, 1] + 0.3).all()))
        out["clean"].append(bool(step[s : s + WINDOW - 1].max() < 0.3))
    return {"start": starts, **{k: np.asarray(v) for k, v in out.items()}}


def score(kind: str, f: dict[str, np.ndarray]) -> np.ndarray:
    """Lower is better; inf where the window is not of that kind."""
    ok = f["upright"] & f["clean"]
    inf = np.full(len(f["start"]), np.inf)
    if kind == "walk":
        ok &= (f["speed"] > 0.9) & (f["speed"] < 1.7) & (f["lift"] < 0.2)
        val = np.abs(f["speed"] - 1.25)
    elif kind == "run":
        ok &= (f["speed"] > 2.2) & (f["speed"] < 5.0)
        val = np.abs(f["speed"] - 3.0)
    elif kind == "reach":
        ok &= (f["still"] < 0.3) & (f["reach"] < 1.0) & (f["hip"] > 0.7)
        val = -f["reach"]
    elif kind == "sit":
        ok &= (f["still"] < 0.4) & (f["hip"] > 0.2)
        val = f["hip"]
    elif kind == "jump":
        # off the floor and back on it within the window (not climbing onto something)
        ok &= (f["lift"] < 1.0) & (f["ends"] < 0.1) & (f["still"] < 1.5)
        val = -f["lift"]
    else:
        raise ValueError(kind)
    return np.where(ok, val, inf)


def pick_segments(
    data: Path, subjects: tuple[str, ...] | None = None
) -> dict[str, tuple[str, int]]:
    """For each kind, the best ``(clip name, first frame)`` among ``subjects`` (default the
    test subjects; tools/val_sequences.py passes the validation subjects)."""
    from monocap.mocap.cmu import clip_names, load_clip, subject_file
    from monocap.mocap.split import TEST_SUBJECTS

    best: dict[str, tuple[float, str, int]] = {}
    kinds = sorted({k for k, *_ in PLAN})
    for subject in TEST_SUBJECTS if subjects is None else subjects:
        path = subject_file(data, subject)
        if not path.is_file():
            continue
        for name in clip_names(path):
            clip = load_clip(data, name)
            feats = window_features(clip.positions)
            if not feats:
                continue
            for kind in kinds:
                s = score(kind, feats)
                i = int(np.argmin(s))
                if np.isfinite(s[i]) and s[i] < best.get(kind, (np.inf,))[0]:
                    best[kind] = (float(s[i]), name, int(feats["start"][i]))
    return {k: (name, start) for k, (_, name, start) in best.items()}


def retarget_segment(data: Path, name: str, start: int, out: Path) -> None:
    """Retarget frames ``start .. start + WINDOW`` of a clip into ``out`` (.npz)."""
    from monocap.body import load_body_model
    from monocap.mocap.cmu import load_clip
    from monocap.mocap.retarget import retarget_clip, save_retargeted

    clip = load_clip(data, name)
    seg = dataclasses.replace(
        clip,
        positions=clip.positions[start : start + WINDOW],
        rotations=clip.rotations[start : start + WINDOW],
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    save_retargeted(out, retarget_clip(load_body_model(), seg))


def sequences(
    data: Path, root: Path, cache: Cache, names: list[str] | None = None
) -> tuple[list[Sequence], dict, dict]:
    """The unseen sequences (all, or those in ``names``; their motion files retargeted when
    missing), the cache-key extras and the segments chosen."""
    from acc_common import file_digest

    spec = {"subjects": "test", "data": cache.files_key(sorted(data.glob("[0-9]*.npz")))}
    segments = cache.get("unseen", "segments", spec)
    if segments is None:
        print("unseen: choosing segments ...", file=sys.stderr, flush=True)
        segments = pick_segments(data)
        cache.put("unseen", "segments", spec, segments)
    seqs, extra = [], {}
    for i, (kind, view, size, travel) in enumerate(PLAN):
        if kind not in segments:
            continue
        name, start = segments[kind]
        label = f"{kind}-{view}-{size.split('x')[1]}p"
        if names and label not in names:
            continue
        motion = root / "unseen-motions" / f"{name}_{start}-{cache.code}.npz"
        if not motion.is_file():
            print(f"unseen: retargeting {name} from frame {start} ...", file=sys.stderr)
            retarget_segment(data, name, start, motion)
        seq = Sequence(
            label,
            100 + i,
            str(motion),
            view,
            size=size,
            frames=WINDOW,
            fps=FPS,
            travel=travel,
        )
        seqs.append(seq)
        extra[seq.name] = {"motion": file_digest(motion), "clip": name, "start": start}
    return seqs, extra, segments
