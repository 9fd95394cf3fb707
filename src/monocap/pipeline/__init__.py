"""The library API: the pipeline's stages as functions on a source and a work directory.

    from monocap import pipeline

    summary = pipeline.run("clip.mp4", "work", pipeline.DetectOptions(focal=1400.0))
    print(summary["fit"].computed, summary.results)   # work/refine

- ``detect(source, work, DetectOptions(...)) -> StageSummary`` writes ``work/detect``;
- ``fit(work, FitOptions(...)) -> StageSummary`` writes ``work/fit`` (and ``fit/shape.npz``);
- ``refine(work, RefineOptions(...)) -> StageSummary`` writes ``work/refine``;
- ``run(source, work, detect_options, fit_options, refine_options) -> RunSummary``;
- ``synth(out, SynthOptions(...)) -> SynthSummary`` renders a sequence with ground truth;
- ``evaluate(work, EvalOptions(...)) -> EvalSummary`` scores a capture (``eval.json``).

Each takes the keyword run controls ``shard="K/N"`` (not run), ``force`` and ``progress``
(a tqdm bar on stderr). The options dataclasses hold one field per option of the matching
``monocap`` command, with the same name, validated on construction
(:class:`monocap.errors.UsageError`); the CLI commands only parse them and call these
functions, so a call here writes byte-identical files to the command's. docs/api.md has more.
"""

from monocap.pipeline.detect import DetectOptions, detect
from monocap.pipeline.evaluate import EvalOptions, EvalStage, EvalSummary, evaluate
from monocap.pipeline.fit import (
    FitOptions,
    KeypointDefs,
    PofSource,
    PosePrior,
    Projection,
    UpperBody,
    fit,
)
from monocap.pipeline.refine import RefineOptions, refine
from monocap.pipeline.run import run
from monocap.pipeline.summary import RunSummary, StageSummary
from monocap.pipeline.synth import FrameFormat, SynthOptions, SynthSummary, synth

__all__ = [
    "DetectOptions",
    "EvalOptions",
    "EvalStage",
    "EvalSummary",
    "FitOptions",
    "FrameFormat",
    "KeypointDefs",
    "PofSource",
    "PosePrior",
    "Projection",
    "RefineOptions",
    "RunSummary",
    "StageSummary",
    "SynthOptions",
    "SynthSummary",
    "UpperBody",
    "detect",
    "evaluate",
    "fit",
    "refine",
    "run",
    "synth",
]
