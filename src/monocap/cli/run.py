"""``monocap run SOURCE --out WORK``: detect, fit and refine in one resumable command.

It takes every option of the three stage commands (their options builders). ``--shard``
is refused with the one line :data:`monocap.pipeline.run.NO_SHARD` (exit 2): fit estimates
one shape from the whole sequence's detections and the lifter reads neighbouring frames,
so a cluster runs the stages one by one (docs/cli.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import (
    ForceOpt,
    OutOpt,
    QuietOpt,
    SourceArg,
    all_failed_error,
    summary_line,
    with_options,
)
from monocap.cli.detect import detect_options
from monocap.cli.errors import handle_errors
from monocap.cli.fit import fit_options
from monocap.cli.refine import refine_options
from monocap.errors import UsageError
from monocap.pipeline import DetectOptions, FitOptions, RefineOptions, RunSummary
from monocap.pipeline import run as run_pipeline
from monocap.pipeline.run import NO_SHARD


@handle_errors
@with_options(detect_options=detect_options, fit_options=fit_options, refine_options=refine_options)
def run(
    source: SourceArg,
    out: OutOpt = Path("monocap-out"),
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    refine: Annotated[
        bool, typer.Option("--refine/--no-refine", help="Run the refine stage too.")
    ] = True,
    jobs: Annotated[
        int,
        typer.Option(
            help="Processes for refine: windows are refined while fit goes on; the files "
            "are the same for any number."
        ),
    ] = 2,
    shard: Annotated[
        str | None,
        typer.Option(hidden=True, show_default=False, help="Refused, saying why (docs/cli.md)."),
    ] = None,
    *,
    detect_options: DetectOptions,
    fit_options: FitOptions,
    refine_options: RefineOptions,
) -> None:
    """Run detect, fit and refine on SOURCE into WORK; a rerun continues where it stopped.

    Takes every option of detect, fit and refine but --shard: for clusters, run the stages
    one by one with --shard (docs/cli.md), since fit estimates one shape from the whole
    sequence's detections and so waits for every detect shard.
    """
    if shard is not None:
        raise UsageError(NO_SHARD)
    summary = run_pipeline(
        source,
        out,
        detect_options,
        fit_options,
        refine_options,
        with_refine=refine,
        force=force,
        progress=not quiet,
        jobs=jobs,
    )
    if not quiet:
        _print_table(summary, source, out)
    if summary.stages[-1].all_failed:
        raise all_failed_error(summary.stages[-1])


def _print_table(summary: RunSummary, source: str, out: Path) -> None:
    from monocap.cli.status import stage_status
    from monocap.io.workdir import WorkDir

    for st in summary.stages:
        typer.echo(summary_line(st, st.directory), err=True)
    work = WorkDir(out)
    selected = work.read_meta().selected()
    typer.echo(f"\nmonocap run: {len(selected)} frames of {source}", err=True)
    for s in summary.stages:
        st = stage_status(work, s.stage, selected)
        secs = s.seconds
        rate = f"{st.done / secs:.1f} frames/s" if secs > 0 and st.done else "-"
        typer.echo(
            f"  {s.stage:<7} {st.done:>6} done {st.failed:>5} failed {st.missing:>5} "
            f"missing  {secs:8.1f} s  {rate}",
            err=True,
        )
    typer.echo(
        f"  results: {summary.results}  (export: monocap export {out} --to "
        f"capture.glb; look: monocap report {out})",
        err=True,
    )


def register(app: typer.Typer) -> None:
    app.command("run")(run)
