"""``run(source, work, ...)``: detect, fit and refine in one resumable call."""

from __future__ import annotations

from pathlib import Path

from monocap.errors import UsageError
from monocap.pipeline.detect import DetectOptions, detect
from monocap.pipeline.fit import FitOptions, fit
from monocap.pipeline.refine import RefineOptions, refine
from monocap.pipeline.summary import RunSummary

# Why `run` takes no shard, in the one line `monocap run --shard` exits with (docs/cli.md):
# a shard of run would fit its frames with a shape estimated before the other shards'
# detections exist, and the lifter's windows would read neighbours no shard has yet.
NO_SHARD = (
    "run takes no --shard: fit estimates one shape from every frame's detections and the "
    "lifter reads neighbouring frames, so each stage needs all of the previous one; on a "
    "cluster run `monocap detect --shard K/N`, then fit, then refine, each with --shard "
    "(docs/cli.md)"
)


def run(
    source: str | Path,
    work: str | Path,
    detect_options: DetectOptions | None = None,
    fit_options: FitOptions | None = None,
    refine_options: RefineOptions | None = None,
    *,
    with_refine: bool = True,
    force: bool = False,
    progress: bool = False,
    jobs: int = 1,
) -> RunSummary:
    """Run detect, fit and (``with_refine``) refine on ``source`` into ``work``; a second
    call continues where the first stopped. Same files as the three stage functions, or
    ``monocap run``, with the same options. It takes no ``shard`` (:data:`NO_SHARD` says
    why): for clusters run the stages one by one, each with ``shard``.
    Stops after a stage in which every frame failed.

    ``jobs`` > 1 refines in that many worker processes, each refine window as soon as fit
    has settled it, while fit goes on (:mod:`monocap.pipeline.parallel`); the files are the
    same as with ``jobs=1``.
    """
    if jobs < 1:
        raise UsageError(f"--jobs must be at least 1, not {jobs}")
    if jobs > 1 and with_refine:
        from monocap.pipeline.parallel import fit_and_refine

        first = detect(source, work, detect_options, force=force, progress=progress)
        if first.all_failed:
            return RunSummary((first,))
        fitted, refined = fit_and_refine(
            work, fit_options, refine_options, jobs, force=force, progress=progress
        )
        return RunSummary((first, fitted) if refined is None else (first, fitted, refined))
    steps = [
        lambda: detect(source, work, detect_options, force=force, progress=progress),
        lambda: fit(work, fit_options, force=force, progress=progress),
    ]
    if with_refine:
        steps.append(lambda: refine(work, refine_options, force=force, progress=progress))
    stages = []
    for step in steps:
        stages.append(step())
        if stages[-1].all_failed:  # nothing for the next stage to read
            break
    return RunSummary(tuple(stages))
