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
    context_for_work,
    model_label,
    summary_line,
)
from monocap.cli.errors import handle_errors
from monocap.errors import StageInputMissing, UsageError
from monocap.stage import Shard, run_stage


@handle_errors
def refine(
    work_dir: WorkArg,
    shard: ShardOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    chunk: Annotated[
        int,
        typer.Option(
            help="Restart the recursion every CHUNK frames (0: never), so chunks "
            "can run as separate jobs; shards are cut at chunk boundaries."
        ),
    ] = 0,
    overlap: Annotated[int, typer.Option(help="Frames blended at each chunk seam.")] = 5,
    vertices: Annotated[int, typer.Option(help="Surface vertices tracked by optical flow.")] = 1500,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
) -> None:
    """Remove jitter: track each frame's textured mesh into the next with optical flow.

    Reads the frames, WORK/fit and WORK/detect; writes WORK/refine with fit's layout. Frames
    whose tracking fails keep their fit result, flagged, and restart the recursion.
    """
    from monocap.body import load_body_model
    from monocap.fit.model import KeypointModel
    from monocap.refine.stage import Chunking, RefineStage
    from monocap.refine.tracking import RefineSettings

    if chunk < 0 or overlap < 0 or vertices < 10:
        raise UsageError("--chunk and --overlap must be >= 0 and --vertices >= 10")
    if chunk and overlap >= chunk:
        raise UsageError(f"--overlap ({overlap}) must be smaller than --chunk ({chunk})")
    ctx = context_for_work(work_dir, needs_frames=True)
    if not ctx.work.frame_indices("fit"):
        raise StageInputMissing(f"{work_dir} has no fit results; run `monocap fit` first")
    selected = ctx.meta.selected()
    chunking = Chunking(chunk, overlap if chunk else 0)
    kmodel = KeypointModel(load_body_model(model, model_dir))
    stage = RefineStage(
        kmodel, model_label(model), RefineSettings(n_vertices=vertices), chunking, selected
    )
    indices = chunking.shard_blocks(selected, Shard.parse(shard))
    report = run_stage(stage, ctx, indices, force=force, progress=not quiet)
    if not quiet:
        typer.echo(summary_line(report, ctx.work.stage_dir("refine")), err=True)
    if report.failed and report.computed == 0 and report.skipped == 0:
        raise typer.Exit(code=13)


def register(app: typer.Typer) -> None:
    app.command("refine")(refine)
