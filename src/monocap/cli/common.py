"""Options shared by the stage commands, and the set-up every stage command does.

A stage command parses its options, calls :func:`context_for_source` (detect, run) or
:func:`context_for_work` (fit, refine), then :func:`run_and_summarise`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.camera import Intrinsics, default_intrinsics, focal_intrinsics, load_intrinsics
from monocap.errors import SourceUnreadable, WorkDirMismatch
from monocap.io.sources import open_source
from monocap.io.workdir import WorkDir
from monocap.stage import Shard, Stage, StageContext, StageReport, run_stage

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
        exists=True,
        dir_okay=False,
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
FpsOpt = Annotated[
    float | None,
    typer.Option(help="Frame rate of an image sequence (videos know theirs).", show_default=False),
]


def camera_from_options(
    focal: float | None, intrinsics: Path | None, size: tuple[int, int]
) -> Intrinsics | None:
    """The camera the user asked for, or None when they gave neither option."""
    if intrinsics is not None:
        return load_intrinsics(intrinsics)
    if focal is not None:
        return focal_intrinsics(focal, *size)
    return None


def model_label(model: str) -> str:
    """How results record the ``--model`` they were made with: its name, or the file's."""
    return model if model in ("default", "adam") else Path(model).name


def selection(start: int, end: int | None, step: int) -> dict:
    return {"start": start, "end": end, "step": step}


def context_for_source(
    source: str,
    out: Path,
    start: int = 0,
    end: int | None = None,
    step: int = 1,
    focal: float | None = None,
    intrinsics: Path | None = None,
    fps: float | None = None,
    force: bool = False,
) -> StageContext:
    """Open SOURCE and create or check the work directory ``out`` for it."""
    src = open_source(source, fps=fps)
    work = WorkDir(out)
    camera = camera_from_options(focal, intrinsics, src.info.image_size)
    if camera is None and not work.has_meta():
        camera = default_intrinsics(*src.info.image_size)
    meta = work.init(src.info, camera, selection(start, end, step), force=force)
    return StageContext(work=work, meta=meta, source=src)


def context_for_work(work_dir: Path, needs_frames: bool = False) -> StageContext:
    """Open an existing work directory (and its source again when a stage needs frames)."""
    work = WorkDir(work_dir)
    meta = work.read_meta()
    src = None
    if needs_frames:
        path = meta.source["path"]
        try:
            src = open_source(path, fps=meta.fps or None)
        except SourceUnreadable as err:
            raise SourceUnreadable(f"the work directory's source cannot be opened: {err}") from err
        if src.info.fingerprint != meta.source["fingerprint"]:
            raise WorkDirMismatch(f"the source {path} changed since {work_dir} was made")
    return StageContext(work=work, meta=meta, source=src)


def frames_to_run(ctx: StageContext, shard: str | None) -> list[int]:
    """The work directory's selected frames, cut to this process's shard."""
    return Shard.parse(shard).take(ctx.meta.selected())


def run_and_summarise(
    stage: Stage, ctx: StageContext, shard: str | None, force: bool, quiet: bool
) -> StageReport:
    """Run ``stage`` on this shard's frames and print a one-line summary on stderr."""
    report = run_stage(stage, ctx, frames_to_run(ctx, shard), force=force, progress=not quiet)
    if not quiet:
        typer.echo(summary_line(report, ctx.work.stage_dir(stage.name)), err=True)
    return report


def summary_line(report: StageReport, where: Path) -> str:
    failed = f", {len(report.failed)} failed" if report.failed else ""
    return (
        f"{report.stage}: {report.computed} computed, {report.skipped} already done{failed} "
        f"of {report.selected} frames in {report.seconds:.1f} s -> {where}"
    )
