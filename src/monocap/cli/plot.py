"""``monocap plot WORK``: PNG plots of joint trajectories and per-frame quality."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import WorkArg
from monocap.cli.errors import handle_errors


@handle_errors
def plot(
    work_dir: WorkArg,
    joint: Annotated[
        list[str] | None,
        typer.Option(
            help="Keypoint to plot over time (repeatable): a body name such as "
            "L_shoulder, or group/name such as L_hand/L_index4."
        ),
    ] = None,
    gt: Annotated[
        Path | None,
        typer.Option(
            help="Ground truth to draw as well (gt.npz or a joints npz, docs/eval.md).",
            show_default=False,
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Folder for the PNGs (default WORK/plots).", show_default=False),
    ] = None,
) -> None:
    """Plot joint trajectories (fit vs refine, and ground truth) and per-frame quality.

    The trajectory plot is the analogue of the paper's Fig. 8: x, y and z of one joint in
    camera coordinates over time, per-frame fit against refined.
    """
    from monocap.export.sequence import pick_stage
    from monocap.io.workdir import WorkDir
    from monocap.viz.plots import quality_plot, trajectory_plot
    from monocap.viz.series import quality, trajectories

    work = WorkDir(work_dir)
    meta = work.read_meta()
    folder = out or work.root / "plots"
    for name in joint or ["L_shoulder"]:
        tr = trajectories(work, name, gt)
        path = trajectory_plot(
            folder / f"trajectory_{name.replace('/', '_')}.png",
            tr.frames,
            tr.points,
            name,
            meta.fps,
        )
        typer.echo(str(path))
    q = quality(work, pick_stage(work, None))
    typer.echo(str(quality_plot(folder / "quality.png", q.frames, q.reprojection_px, q.confidence)))


def register(app: typer.Typer) -> None:
    app.command("plot")(plot)
