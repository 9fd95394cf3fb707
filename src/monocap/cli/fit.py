"""``monocap fit WORK``: fit the body model to every frame's detections (docs/fit.md)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import (
    ForceOpt,
    ModelDirOpt,
    ModelOpt,
    QuietOpt,
    ShardOpt,
    WorkArg,
    context_for_work,
    model_label,
    run_and_summarise,
)
from monocap.cli.errors import handle_errors
from monocap.errors import UsageError


class ProjectionChoice(str, Enum):
    perspective = "perspective"
    weak = "weak"


class UpperBodyChoice(str, Enum):
    auto = "auto"
    on = "on"
    off = "off"


@handle_errors
def fit(
    work_dir: WorkArg,
    shard: ShardOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    shape: Annotated[
        Path | None,
        typer.Option(
            exists=True,
            dir_okay=False,
            show_default=False,
            help="Reuse this shape (a shape.npz) instead of estimating one.",
        ),
    ] = None,
    projection: Annotated[
        ProjectionChoice,
        typer.Option(
            help="Camera model: full perspective with meta.json's intrinsics, or the "
            "paper's weak perspective."
        ),
    ] = ProjectionChoice.perspective,
    upper_body: Annotated[
        UpperBodyChoice,
        typer.Option(
            help="Assume torso and legs point straight down (upper-body-only "
            "video): auto = in frames where no knee or ankle is seen."
        ),
    ] = UpperBodyChoice.auto,
    shape_frames: Annotated[
        int, typer.Option(help="Frames, spread over the video, to estimate the shape on.")
    ] = 8,
    shape_weight: Annotated[
        float,
        typer.Option(
            help="Weight of the shape prior R^phi when estimating the "
            "sequence's shape. The default suits the default detector; "
            "lower it (e.g. 1) for a network whose POFs are accurate."
        ),
    ] = 1000.0,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
) -> None:
    """Fit body, hands, feet and face to each frame of WORK/detect; write WORK/fit.

    The shape is estimated first on a spread of confident frames (WORK/fit/shape.npz) and
    then held fixed; each frame starts from the previous frame's fit when there is one.
    """
    from monocap.body import load_body_model
    from monocap.fit.frame import FitSettings
    from monocap.fit.model import KeypointModel
    from monocap.fit.sequence import detected_frames, prepare_shape
    from monocap.fit.stage import FitStage
    from monocap.fit.terms import Weights

    if shape_frames < 1:
        raise UsageError(f"--shape-frames must be at least 1, not {shape_frames}")
    ctx = context_for_work(work_dir)
    detected_frames(ctx)  # fail early, and clearly, without detections
    body = KeypointModel(load_body_model(model, model_dir))
    if not shape_weight >= 0:
        raise UsageError(f"--shape-weight must be >= 0, not {shape_weight}")
    settings = FitSettings(
        projection=projection.value,
        upper_body=upper_body.value,
        weights=Weights(shape=shape_weight),
    )
    seq_shape = prepare_shape(ctx, body, settings, shape, shape_frames, force)
    stage = FitStage(body, model_label(model), seq_shape, settings)
    report = run_and_summarise(stage, ctx, shard, force, quiet)
    if report.failed and report.computed == 0 and report.skipped == 0:
        raise typer.Exit(code=13)


def register(app: typer.Typer) -> None:
    app.command("fit")(fit)
