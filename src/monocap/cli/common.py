"""Options shared by the stage commands, and how a command takes a stage's options.

A stage command is a function ``cmd(arguments, run controls, *, options)`` decorated with
:func:`with_options`: its options are the parameters of an options builder (one parameter
per field of the stage's options dataclass in :mod:`monocap.pipeline`); it calls the
pipeline function and :func:`finish`. ``monocap run`` takes the builders of all three.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from monocap.errors import FrameError
from monocap.pipeline.context import context_for_source, context_for_work, frames_to_run
from monocap.pipeline.summary import StageSummary
from monocap.stage import Stage, StageContext, StageReport, run_stage

__all__ = ["context_for_source", "context_for_work", "finish", "run_and_summarise", "with_options"]

SourceArg = Annotated[
    str, typer.Argument(help="Video file, directory of images, or a quoted glob of images.")
]
WorkArg = Annotated[
    Path, typer.Argument(help="Work directory made by `monocap detect`.", show_default=False)
]
OutOpt = Annotated[Path, typer.Option("--out", "-o", help="Work directory for the results.")]
StartOpt = Annotated[int, typer.Option(help="First source frame index to process.")]
EndOpt = Annotated[
    int | None, typer.Option(help="Stop before this source frame index.", show_default=False)
]
StepOpt = Annotated[int, typer.Option(help="Process every STEP-th frame.")]
ShardOpt = Annotated[
    str | None,
    typer.Option(
        help="Take only the K-th of N contiguous blocks of frames, e.g. 3/10.", show_default=False
    ),
]
ForceOpt = Annotated[
    bool, typer.Option("--force", help="Redo frames that are done; accept another source.")
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or summary.")]
FocalOpt = Annotated[
    float | None,
    typer.Option(
        help="Focal length in pixels (principal point at the image centre).", show_default=False
    ),
]
IntrinsicsOpt = Annotated[
    Path | None,
    typer.Option(
        help="JSON file with fx, fy, cx, cy in pixels.",
        show_default=False,
    ),
]
ModelOpt = Annotated[
    str,
    typer.Option(
        "--model", help="Body model: 'default' (embedded, from Anny), 'adam', or a model .npz."
    ),
]
ModelDirOpt = Annotated[
    Path | None,
    typer.Option(
        "--model-dir",
        help="Directory of the Adam release files (--model adam).",
        show_default=False,
    ),
]
ModelsDirOpt = Annotated[
    Path | None,
    typer.Option(help="Where `monocap models fetch` put the networks.", show_default=False),
]
MaxPixelsOpt = Annotated[
    int | None,
    typer.Option(
        help="Refuse frames larger than this many pixels (default 50 million) before "
        "decoding them.",
        show_default=False,
    ),
]
FpsOpt = Annotated[
    float | None,
    typer.Option(help="Frame rate of an image sequence (videos know theirs).", show_default=False),
]


def run_and_summarise(
    stage: Stage, ctx: StageContext, shard: str | None, force: bool, quiet: bool
) -> StageReport:
    """Run ``stage`` on this shard's frames and print a one-line summary on stderr."""
    report = run_stage(stage, ctx, frames_to_run(ctx, shard), force=force, progress=not quiet)
    if not quiet:
        typer.echo(summary_line(report, ctx.work.stage_dir(stage.name)), err=True)
    return report


def summary_line(report: StageReport | StageSummary, where: Path) -> str:
    failed = f", {len(report.failed)} failed" if report.failed else ""
    return (
        f"{report.stage}: {report.computed} computed, {report.skipped} already done{failed} "
        f"of {report.selected} frames in {report.seconds:.1f} s -> {where}"
    )


def finish(summary: StageSummary, quiet: bool) -> None:
    """The one-line summary on stderr; exit code 13 when every frame failed."""
    if not quiet:
        typer.echo(summary_line(summary, summary.directory), err=True)
    if summary.all_failed:
        raise all_failed_error(summary)


def all_failed_error(summary: StageSummary) -> FrameError:
    """Exit 13 with its one line: no frame could be processed, and the first reason."""
    first = min(summary.failed)
    return FrameError(
        f"{summary.stage}: none of the {len(summary.failed)} frames could be processed "
        f"(frame {first}: {summary.failed[first]}; every reason is in "
        f"{summary.directory}/NNNNNN.failed.json)"
    )


def with_options(**builders: Callable[..., Any]) -> Callable[[Callable], Callable]:
    """Give a command the parameters of options builders, and call it with what they built.

    ``@with_options(options=fit_options)`` on ``fit(work_dir, ..., *, options)`` makes every
    parameter of ``fit_options`` (typer-annotated, one per options field) an option of the
    command and passes ``options=fit_options(**those values)``. A parameter that two builders
    share (``--model`` for fit and refine) must be declared the same way in both (the same
    ``Annotated`` alias and default); anything else is a TypeError at import time.
    """

    def decorate(command: Callable) -> Callable:
        own = [
            p
            for p in inspect.signature(command, eval_str=True).parameters.values()
            if p.name not in builders
        ]
        merged = {p.name: p for p in own}
        takes: dict[str, tuple[str, ...]] = {}
        for key, builder in builders.items():
            params = inspect.signature(builder, eval_str=True).parameters.values()
            takes[key] = tuple(p.name for p in params)
            for p in params:
                have = merged.setdefault(p.name, p.replace(kind=p.KEYWORD_ONLY))
                if (have.annotation, have.default) != (p.annotation, p.default):
                    raise TypeError(f"{command.__name__}: option {p.name!r} declared twice")
        own_names = {p.name for p in own}

        @functools.wraps(command)
        def wrapper(**values: Any) -> Any:
            built = {k: builders[k](**{n: values[n] for n in takes[k]}) for k in builders}
            return command(**{n: v for n, v in values.items() if n in own_names}, **built)

        params = list(merged.values())
        wrapper.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        wrapper.__annotations__ = {p.name: p.annotation for p in params}
        return wrapper

    return decorate
