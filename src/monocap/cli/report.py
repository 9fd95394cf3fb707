"""``monocap report WORK``: one self-contained HTML page on the capture's quality."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import WorkArg
from monocap.cli.errors import handle_errors
from monocap.errors import MonocapError, StageInputMissing, UsageError


@handle_errors
def report(
    work_dir: WorkArg,
    to: Annotated[
        Path | None,
        typer.Option(help="HTML file to write (default WORK/report.html).", show_default=False),
    ] = None,
    thumbs: Annotated[int, typer.Option(help="Overlay thumbnails, spread over the video.")] = 12,
    joint: Annotated[
        str, typer.Option(help="Keypoint whose trajectory is plotted.")
    ] = "L_shoulder",
    viewer: Annotated[
        bool,
        typer.Option(help="Include the interactive 3D view (three.js, installed by make install)."),
    ] = True,
) -> None:
    """Write a quality report: overlays, plots, and a per-frame table of what worked."""
    from monocap.cli.common import context_for_work
    from monocap.cli.status import stage_status
    from monocap.export.sequence import pick_stage
    from monocap.fit.stage import stature_text
    from monocap.io.npz import write_bytes_atomic
    from monocap.io.output import refuse_own_paths
    from monocap.viz.plots import quality_plot, trajectory_plot
    from monocap.viz.report import frame_rows, render_html
    from monocap.viz.series import quality, trajectories

    ctx = context_for_work(work_dir)
    work, meta = ctx.work, ctx.meta
    target = to or work.root / "report.html"
    if to is not None:
        refuse_own_paths(to, work, meta.source.get("path"))
        if to.is_dir():
            raise UsageError(f"--to {to}: is a directory; give a file name")
    try:
        stage = pick_stage(work, None)
    except StageInputMissing:
        stage = None
    if stage is None and not work.frame_indices("detect"):
        raise StageInputMissing(f"{work_dir} has no results yet; run `monocap run` first")
    rows = frame_rows(work, stage)
    selected = meta.selected()
    statuses = [
        stage_status(work, s, selected) for s in work.stages() if s in ("detect", "fit", "refine")
    ]
    counts = [(st.stage, st.done, st.failed, st.missing) for st in statuses]
    pics: list[tuple[int, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        plots = []
        if stage is not None:
            tr = trajectories(work, joint)
            plots.append(
                trajectory_plot(Path(tmp) / "trajectory.png", tr.frames, tr.points, joint, meta.fps)
            )
            q = quality(work, stage)
            plots.append(
                quality_plot(Path(tmp) / "quality.png", q.frames, q.reprojection_px, q.confidence)
            )
            pics = _thumbnails(work_dir, stage, thumbs)
        summary = [
            (
                "source",
                f"{meta.source['path']} ({meta.source['kind']}, "
                f"{meta.image_size[0]}x{meta.image_size[1]}, {meta.fps:g} fps)",
            ),
            ("frames", f"{len(selected)} selected of {meta.frame_count}"),
            ("camera", f"fx {meta.camera.fx:.1f}, fy {meta.camera.fy:.1f} ({meta.camera.origin})"),
            ("results from", stage or "detect only"),
            ("stature", stature_text(work.root) or "not fitted"),
            ("versions", ", ".join(f"{k} {v}" for k, v in sorted(meta.versions.items()))),
        ]
        sections = ()
        if stage is not None:
            from monocap.evaluate.selfcheck_work import check_work
            from monocap.viz.report import eval_section

            sections = (eval_section(check_work(work_dir)),)
            if viewer:
                sections = (*_viewer(work_dir, stage), *sections)
        page = render_html(
            f"monocap report: {work_dir}", summary, counts, plots, pics, rows, sections
        )
    target.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(target, page.encode())
    typer.echo(str(target))


def _thumbnails(work_dir: Path, stage: str, n: int) -> list[tuple[int, str]]:
    """Overlay thumbnails, or none (with a note) when the source cannot be read any more."""
    from monocap.cli.common import context_for_work
    from monocap.viz.report import thumbnails

    try:
        ctx = context_for_work(work_dir, needs_frames=True)
    except MonocapError as err:
        typer.echo(f"monocap: note: no overlays ({err})", err=True)
        return []
    return thumbnails(ctx.work, ctx.source, stage, n)


def _viewer(work_dir: Path, stage: str) -> tuple[str, ...]:
    """The 3D view section, or none (with a note) when three.js is not installed."""
    from monocap.cli.common import context_for_work
    from monocap.viz.viewer import find_three, node_modules, viewer_for_work

    three = find_three()
    if three is None:
        typer.echo(
            f"monocap: note: no 3D view (three.js not found in {node_modules()}; "
            "`make install` puts it there, or set MONOCAP_NODE_MODULES)",
            err=True,
        )
        return ()
    try:
        ctx = context_for_work(work_dir, needs_frames=True)
        source = ctx.source
    except MonocapError:
        ctx, source = context_for_work(work_dir), None  # the 3D view without video frames
    return (viewer_for_work(ctx.work, source, stage, three),)


def register(app: typer.Typer) -> None:
    app.command("report")(report)
