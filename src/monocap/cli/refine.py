"""``monocap refine WORK``: temporal refinement by texture consistency (docs/refine.md)."""

from __future__ import annotations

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
from monocap.pipeline import RefineOptions
from monocap.pipeline import refine as run_refine

ChunkOpt = Annotated[
    int,
    typer.Option(
        help="Restart the recursion every CHUNK frames (0: never), so chunks "
        "can run as separate jobs; shards are cut at chunk boundaries."
    ),
]
OverlapOpt = Annotated[int, typer.Option(help="Frames blended at each chunk seam.")]
VerticesOpt = Annotated[int, typer.Option(help="Surface vertices tracked by optical flow.")]


def refine_options(
    chunk: ChunkOpt = 0,
    overlap: OverlapOpt = 5,
    vertices: VerticesOpt = 1500,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
) -> RefineOptions:
    """The options of refine (and run): one parameter per field of RefineOptions."""
    return RefineOptions(
        chunk=chunk, overlap=overlap, vertices=vertices, model=model, model_dir=model_dir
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
    """Remove jitter: track each frame's textured mesh into the next with optical flow.

    Reads the frames, WORK/fit and WORK/detect; writes WORK/refine with fit's layout. Frames
    whose tracking fails keep their fit result, flagged, and restart the recursion.
    """
    summary = run_refine(work_dir, options, shard=shard, force=force, progress=not quiet)
    finish(summary, quiet)


def register(app: typer.Typer) -> None:
    app.command("refine")(refine)
