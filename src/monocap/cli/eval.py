"""``monocap eval WORK [--gt GT]``: score a capture against ground truth, or without it by
its own consistency (docs/eval.md). Parses :class:`monocap.pipeline.EvalOptions` and calls
:func:`monocap.pipeline.evaluate`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import with_options
from monocap.cli.errors import handle_errors
from monocap.pipeline import EvalOptions, EvalStage
from monocap.pipeline import evaluate as run_evaluate


def eval_options(
    gt: Annotated[
        Path | None,
        typer.Option(
            "--gt",
            show_default=False,
            help="Ground truth: a `monocap synth` folder or gt.npz, a joints npz, or "
            "a COCO-WholeBody .json. Without it, every stage is scored by the figures "
            "that need no truth (WORK/eval-self.json).",
        ),
    ] = None,
    stage: Annotated[EvalStage, typer.Option(help="Which stage's results to score.")] = (
        EvalStage.fit
    ),
    out: Annotated[
        Path | None,
        typer.Option(
            help="Where to write the scores (default WORK/eval.json, "
            "WORK/eval-refine.json for --stage refine, WORK/eval-self.json without --gt).",
            show_default=False,
        ),
    ] = None,
    in_image_only: Annotated[
        bool,
        typer.Option(
            "--in-image-only",
            help="Score 3D points only where the true 2D point "
            "is inside the image (upper-body framings).",
        ),
    ] = False,
    person: Annotated[
        int | None,
        typer.Option(
            "--person",
            min=0,
            help="With several people (detect --max-people): score this track id "
            "(default name WORK/eval-person<ID>.json).",
            show_default=False,
        ),
    ] = None,
) -> EvalOptions:
    """The options of eval: one parameter per field of EvalOptions."""
    return EvalOptions(gt=gt, stage=stage, out=out, in_image_only=in_image_only, person=person)


@handle_errors
@with_options(options=eval_options)
def eval_command(
    work_dir: Annotated[
        Path,
        typer.Argument(
            help="Work directory with detect and fit/refine results.", show_default=False
        ),
    ],
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Do not print the table.")] = False,
    *,
    options: EvalOptions,
) -> None:
    """MPJPE and PA-MPJPE per body, hands, feet and face; 2D error and PCK; acceleration
    error and jitter; detection rates. Writes eval.json and prints a table. Without --gt:
    2D distance to the detections, acceleration, bone-length spread, foot skating, ground
    penetration and frame counts per stage (fit, refine, fit filtered)."""
    done = run_evaluate(work_dir, options)
    if not quiet:
        typer.echo("\n".join(done.table))
        what = "scores" if options.gt is not None else "figures"
        typer.echo(f"{what} -> {done.path}", err=True)


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_command)
