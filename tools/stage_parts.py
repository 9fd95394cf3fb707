"""Where a stage's CPU time goes: one in-process run of `monocap fit` or `monocap refine`
on a work directory, with timers around its parts.

    python tools/stage_parts.py refine WORK [--one-thread]
    python tools/stage_parts.py fit WORK

Reruns the stage with ``--force`` (its results are rewritten, the same bytes) and prints, per
part, CPU milliseconds per selected frame (``time.process_time``: every thread of the
process) and the number of calls, then the whole run's, imports included. Parts nest (a
view's rasteriser is inside the view), so the rows do not add up. fit's rows are its LM
stages by name (a warm frame's restarts counted in), the shape pass and the lifter.
``--one-thread``: OpenCV on one thread (numpy's BLAS follows ``OPENBLAS_NUM_THREADS``).
A diagnostic for speed work (docs/refine.md, "Fifth round"), not a benchmark: the
machine's drift between runs is several per cent, so compare alternating runs.
"""

from __future__ import annotations

import argparse
import collections
import functools
import importlib
import sys
import time
from pathlib import Path

# (module, attribute path, label): the parts timed, per stage.
REFINE_PARTS = (
    ("monocap.refine.stage", "RefineStage._read", "inputs: records, lifter, problem"),
    ("monocap.refine.stage", "RefineStage.input_fingerprint", "inputs: window fingerprint"),
    ("monocap.stage", "StageContext.load", "records read (all stages)"),
    ("monocap.refine.stage", "lifted_measurements", "lifter"),
    ("monocap.refine.stage", "make_view", "views"),
    ("monocap.refine.pairs", "skin_mesh", "views: skinning"),
    ("monocap.refine.pairs", "rasterize", "views: rasteriser"),
    ("monocap.refine.segment", "PersonSegmenter.mask", "views: segmentation"),
    ("monocap.refine.stage", "pair_flow", "flow pairs"),
    ("monocap.refine.pairs", "synthetic_image", "flow pairs: synthetic image"),
    ("monocap.refine.flow", "farneback", "flow pairs: Farneback"),
    ("monocap.refine.stage", "linearise_vertices", "vertex linearisations"),
    ("monocap.refine.stage", "WindowSolver.solve", "window solve"),
    ("monocap.fit.objective", "StageObjective.evaluate", "window solve: data terms"),
    ("monocap.fit.model", "KeypointModel.evaluate_rows", "window solve: model keypoints"),
    ("monocap.refine.window", "Blocks.add", "window solve: normal equations"),
    ("monocap.refine.stage", "summarise", "records: term values"),
)
FIT_PARTS = (
    ("monocap.fit.sequence", "prepare_shape", "shape pass"),
    ("monocap.stage", "StageContext.load", "records read (all stages)"),
    ("monocap.fit.stage", "lifted_measurements", "lifter"),
    ("monocap.fit.solver", "summarise", "term values"),
)


class Timers:
    """CPU seconds and calls per label."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self.calls: collections.Counter[str] = collections.Counter()

    def wrap(self, module: str, attr: str, label: str) -> None:
        """Replace ``module.attr`` (a function or ``Class.method``) by a timed call."""
        owner = importlib.import_module(module)
        *path, name = attr.split(".")
        for part in path:
            owner = getattr(owner, part)
        inner = getattr(owner, name)

        @functools.wraps(inner)
        def timed(*args, **kwargs):
            start = time.process_time()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds[label] += time.process_time() - start
                self.calls[label] += 1

        setattr(owner, name, timed)

    def wrap_fit_stages(self) -> None:
        """fit's LM stages, one row per stage name."""
        solver = importlib.import_module("monocap.fit.solver")
        inner = solver.solve_stage

        @functools.wraps(inner)
        def timed(problem, model, params, layout, spec, **kwargs):
            start = time.process_time()
            try:
                return inner(problem, model, params, layout, spec, **kwargs)
            finally:
                label = f"LM stage {spec.name}"
                self.seconds[label] += time.process_time() - start
                self.calls[label] += 1

        solver.solve_stage = timed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stage", choices=("fit", "refine"))
    ap.add_argument("work", type=Path)
    ap.add_argument("--one-thread", action="store_true", help="OpenCV on one thread")
    args = ap.parse_args()
    if args.one_thread:
        import cv2

        cv2.setNumThreads(1)
    start = time.process_time()
    timers = Timers()
    for module, attr, label in REFINE_PARTS if args.stage == "refine" else FIT_PARTS:
        timers.wrap(module, attr, label)
    if args.stage == "fit":
        timers.wrap_fit_stages()
    from monocap.cli.app import app
    from monocap.io.workdir import WorkDir

    try:
        app([args.stage, str(args.work), "--quiet", "--force"], standalone_mode=False)
    except SystemExit as err:
        if err.code:
            raise
    total = time.process_time() - start
    n = max(len(WorkDir(args.work).frame_indices(args.stage)), 1)
    print(f"{args.stage} of {args.work}: {n} frames; CPU ms per frame")
    print("| part | ms per frame | calls |\n|---|---:|---:|")
    for label, sec in sorted(timers.seconds.items(), key=lambda kv: -kv[1]):
        print(f"| {label} | {1e3 * sec / n:.1f} | {timers.calls[label]} |")
    print(f"| whole run in this process (imports included) | {1e3 * total / n:.1f} | |")


if __name__ == "__main__":
    sys.exit(main())
