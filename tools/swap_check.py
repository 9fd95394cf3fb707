"""Fit's left/right labelling (monocap.fit.swaps) on detected sequences, against the truth
where there is one (docs/fit.md, "Left/right swaps").

For each work directory (or, for folders prepared by ``tools/val_sequences.py prepare``, each
``LABEL/work`` beside ``LABEL/clip/gt.npz``) prints the frames fit relabels, as a pattern
(``x``: relabelled) under the truth's swapped frames (detected shoulders and hips both on
the wrong sides, ``tools/lifter_renders.py``), and the CPU time of the labelling::

    python tools/swap_check.py /work/wt/valset                     # every prepared sequence
    python tools/swap_check.py WORK [WORK ...] --flip-cost 0.02    # any work directories
    python tools/swap_check.py WORK --max-facing 1                 # without the facing bound

Only renders of VALIDATION subjects may steer choices (tools/val_sequences.py makes those).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from monocap.fit import swaps
from monocap.fit.pof_source import LIFT_FIELDS, window_inputs
from monocap.io.npz import read_npz
from monocap.stage import format_ranges


def work_dirs(paths: list[Path]) -> list[tuple[str, Path, Path | None]]:
    """(label, work directory, gt.npz or None) for each path given."""
    out = []
    for p in paths:
        if (p / "detect").is_dir():
            out.append((p.name, p, None))
            continue
        for seq in sorted(q.parent.parent for q in p.glob("*/clip/gt.npz")):
            out.append((seq.name, seq / "work", seq / "clip"))
    return out


def detections(work: Path) -> tuple[np.ndarray, np.ndarray]:
    """uv ``(F, 24, 2)`` and conf ``(F, 24)`` of every detect record, in frame order."""
    records = []
    for f in sorted((work / "detect").glob("[0-9]*.npz")):
        rec = read_npz(f, LIFT_FIELDS)
        records.append(rec if all(k in rec for k in LIFT_FIELDS) else None)
    return window_inputs(records)


def truth_pattern(clip: Path, uv: np.ndarray) -> np.ndarray:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from lifter_renders import load, swapped_frames

    s = load(clip.parent)
    t_uv = s["true_uv"]
    box = (np.nanmax(t_uv[:, :18], axis=1) - np.nanmin(t_uv[:, :18], axis=1)).max(axis=1)
    return swapped_frames(t_uv, uv, box) & np.isfinite(uv[:, 2, 0])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("paths", type=Path, nargs="+")
    ap.add_argument("--flip-cost", type=float, default=swaps.FLIP_COST)
    ap.add_argument("--back-cost", type=float, default=swaps.BACK_COST)
    ap.add_argument("--max-facing", type=float, default=swaps.MAX_FACING)
    args = ap.parse_args(argv)
    for label, work, clip in work_dirs(args.paths):
        uv, conf = detections(work)
        t0 = time.process_time()
        got = swaps.swap_states(uv, conf, args.flip_cost, args.back_cost, args.max_facing)
        ms = 1000.0 * (time.process_time() - t0)
        frames = format_ranges([int(i) for i in np.flatnonzero(got)]) or "none"
        print(
            f"{label}: {int(got.sum())} of {len(got)} frames relabelled ({frames}); "
            f"{ms / max(len(got), 1):.3f} CPU ms per frame"
        )
        if clip is not None:
            truth = truth_pattern(clip, uv)
            print("  truth   " + "".join("x" if v else "." for v in truth))
            print("  fit     " + "".join("x" if v else "." for v in got))
    return 0


if __name__ == "__main__":
    sys.exit(main())
