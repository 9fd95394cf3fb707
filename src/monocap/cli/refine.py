"""``monocap refine WORK``: temporal refinement by texture consistency (docs/refine.md)."""

from __future__ import annotations

from typing import Annotated

import typer

from monocap.cli.common import (
    ForceOpt,
    ModelDirOpt,
    ModelOpt,
    ModelsDirOpt,
    QuietOpt,
    ShardOpt,
    WorkArg,
    finish,
    with_options,
)
from monocap.cli.errors import handle_errors
from monocap.pipeline import RefineOptions
from monocap.pipeline import refine as run_refine

ChunkOpt = Annotated[
    int,
    typer.Option(
        help="Frames solved as one window; chunks can run as separate jobs (shards are "
        "cut at chunk boundaries) and give the files of one run."
    ),
]
OverlapOpt = Annotated[
    int, typer.Option(help="Context frames solved with each chunk on either side.")
]
VerticesOpt = Annotated[
    int, typer.Option(help="Surface vertices carrying the texture-consistency term.")
]
SegmentationOpt = Annotated[
    bool,
    typer.Option(
        "--segmentation/--no-segmentation",
        help="Take texture only where selfie_segmentation sees the person.",
    ),
]
SmoothnessOpt = Annotated[
    float, typer.Option(help="Scale of the acceleration weights (1: the tuned default).")
]


def refine_options(
    chunk: ChunkOpt = 32,
    overlap: OverlapOpt = 8,
    vertices: VerticesOpt = 800,
    segmentation: SegmentationOpt = True,
    smoothness: SmoothnessOpt = 1.0,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
    models_dir: ModelsDirOpt = None,
) -> RefineOptions:
    """The options of refine (and run): one parameter per field of RefineOptions."""
    return RefineOptions(
        chunk=chunk,
        overlap=overlap,
        vertices=vertices,
        segmentation=segmentation,
        smoothness=smoothness,
        model=model,
        model_dir=model_dir,
        models_dir=models_dir,
    )


@handle_errors
@with_options(options=refine_options)
def refine(
    work_dir: WorkArg,
    shard: ShardOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    *,
    options: RefineOptions,
) -> None:
    """Remove jitter: solve windows of frames for smooth motion that stays on the person.

    Reads the frames, WORK/fit and WORK/detect; writes WORK/refine with fit's layout. Each
    window is anchored to the detections and the fit's root, carries the textured mesh from
    frame to frame with optical flow, and penalises acceleration (docs/refine.md).
    """
    summary = run_refine(work_dir, options, shard=shard, force=force, progress=not quiet)
    finish(summary, quiet)


def register(app: typer.Typer) -> None:
    app.command("refine")(refine)
