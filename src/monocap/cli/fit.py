"""``monocap fit WORK``: fit the body model to every frame's detections (docs/fit.md)."""

from __future__ import annotations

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
    finish,
    with_options,
)
from monocap.cli.errors import handle_errors
from monocap.pipeline import FitOptions, KeypointDefs, PofSource, PosePrior, Projection, UpperBody
from monocap.pipeline import fit as run_fit

ShapeOpt = Annotated[
    Path | None,
    typer.Option(
        show_default=False,
        help="Reuse this shape (a shape.npz) instead of estimating one.",
    ),
]
ProjectionOpt = Annotated[
    Projection,
    typer.Option(
        help="Camera model: full perspective with meta.json's intrinsics, or the "
        "paper's weak perspective."
    ),
]
UpperBodyOpt = Annotated[
    UpperBody,
    typer.Option(
        help="Assume torso and legs point straight down (upper-body-only "
        "video): auto = in frames where no knee or ankle is seen."
    ),
]
ShapeFramesOpt = Annotated[
    int, typer.Option(help="Frames, spread over the video, to estimate the shape on.")
]
ShapeWeightOpt = Annotated[
    float,
    typer.Option(
        help="Weight of the shape prior R^phi when estimating the "
        "sequence's shape. The default suits the default detector; "
        "lower it (e.g. 1) for a network whose POFs are accurate."
    ),
]
PofSourceOpt = Annotated[
    PofSource,
    typer.Option(
        help="Body part directions for the POF term: the 2D-to-3D lifter (a window of 2D "
        "keypoints, docs/lifter.md), MediaPipe's world landmarks, or both weighted by "
        "their confidences."
    ),
]
LifterWeightOpt = Annotated[
    float, typer.Option(help="Factor on the lifter's confidences against MediaPipe's.")
]
KeypointsOpt = Annotated[
    KeypointDefs,
    typer.Option(
        help="Points the 2D terms compare with the detections: the default detector's own "
        "keypoints on the body model (learned, docs/fit.md) or the model's keypoints."
    ),
]

PosePriorOpt = Annotated[
    PosePrior,
    typer.Option(
        help="Body pose prior: the anatomical Gaussian, the Gaussian mixture learned "
        "from CMU motion capture, or both (docs/fit.md)."
    ),
]

HeightOpt = Annotated[
    float | None,
    typer.Option(
        show_default=False,
        help="The subject's height (stature, soles to top of head) in metres, when known: "
        "the shape is estimated at that height, which fixes the person's size and so "
        "their distance (default: a prior centred on 1.70 m).",
    ),
]


def fit_options(
    shape: ShapeOpt = None,
    projection: ProjectionOpt = Projection.perspective,
    upper_body: UpperBodyOpt = UpperBody.auto,
    shape_frames: ShapeFramesOpt = 8,
    shape_weight: ShapeWeightOpt = 1000.0,
    pose_prior: PosePriorOpt = PosePrior.learned,
    height: HeightOpt = None,
    pof_source: PofSourceOpt = FitOptions.pof_source,
    lifter_weight: LifterWeightOpt = 1.0,
    keypoints: KeypointsOpt = FitOptions.keypoints,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
) -> FitOptions:
    """The options of fit (and run): one parameter per field of FitOptions."""
    return FitOptions(
        shape=shape,
        projection=projection,
        upper_body=upper_body,
        shape_frames=shape_frames,
        shape_weight=shape_weight,
        pose_prior=pose_prior,
        height=height,
        pof_source=pof_source,
        lifter_weight=lifter_weight,
        keypoints=keypoints,
        model=model,
        model_dir=model_dir,
    )


@handle_errors
@with_options(options=fit_options)
def fit(
    work_dir: WorkArg,
    shard: ShardOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    *,
    options: FitOptions,
) -> None:
    """Fit body, hands, feet and face to each frame of WORK/detect; write WORK/fit.

    The shape is estimated first on a spread of confident frames (WORK/fit/shape.npz) and
    then held fixed; each frame starts from the previous frame's fit when there is one.
    """
    summary = run_fit(work_dir, options, shard=shard, force=force, progress=not quiet)
    finish(summary, quiet)


def register(app: typer.Typer) -> None:
    app.command("fit")(fit)
