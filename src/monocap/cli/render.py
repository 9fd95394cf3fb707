"""``monocap render WORK --to overlay.mp4``: the fitted mesh drawn over the source frames."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import ModelDirOpt, ModelOpt, QuietOpt, WorkArg
from monocap.cli.errors import handle_errors
from monocap.cli.export import FramesOpt, PersonOpt, StageOpt


@handle_errors
def render(
    work_dir: WorkArg,
    to: Annotated[
        Path,
        typer.Option(
            "--to",
            help="Output: .mp4 (MPEG-4), .avi (Motion-JPEG), or .png / a "
            "folder name for PNG frames.",
            show_default=False,
        ),
    ],
    side_view: Annotated[
        bool, typer.Option("--side-view", help="Add a panel with the mesh seen from the side.")
    ] = False,
    keypoints: Annotated[
        bool,
        typer.Option(
            "--keypoints", help="Draw the model's keypoints (dots) and the detected ones (rings)."
        ),
    ] = False,
    stage: StageOpt = None,
    frames: FramesOpt = None,
    opacity: Annotated[float, typer.Option(help="Mesh opacity over the frame, 0 to 1.")] = 0.7,
    person: PersonOpt = None,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Overlay WORK's mesh (refine, else fit) on its source frames, shaded in software.

    Every selected frame is written, so the overlay keeps the video's timing; frames
    without a result are shown plain and labelled. With several people (detect
    --max-people) each is drawn in its own colour with its track number.
    """
    from monocap.body import load_body_model
    from monocap.errors import UsageError
    from monocap.export.sequence import parse_frame_range
    from monocap.export.video import output_kind, render_work
    from monocap.viz.overlay import OverlayStyle

    output_kind(to)
    if not 0.0 <= opacity <= 1.0:
        raise UsageError(f"--opacity must be between 0 and 1, not {opacity}")
    rng = parse_frame_range(frames)
    body = load_body_model(model, model_dir)
    result = render_work(
        work_dir,
        to,
        body,
        None if stage is None else stage.value,
        rng,
        side_view=side_view,
        keypoints=keypoints,
        style=OverlayStyle(opacity=opacity),
        progress=not quiet,
        person=person,
    )
    if not quiet:
        typer.echo(result.summary(), err=True)


def register(app: typer.Typer) -> None:
    app.command("render")(render)
