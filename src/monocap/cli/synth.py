"""``monocap synth OUT``: render a synthetic sequence with exact ground truth (docs/eval.md).

The command parses its options into :class:`monocap.pipeline.SynthOptions` and calls
:func:`monocap.pipeline.synth`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import with_options
from monocap.cli.errors import handle_errors
from monocap.pipeline import FrameFormat, SynthOptions
from monocap.pipeline import synth as run_synth


def synth_options(
    frames: Annotated[int, typer.Option(help="Number of frames.")] = 24,
    motion: Annotated[
        str,
        typer.Option(
            help="gesture, walk, turn, face, a BVH file (see --joint-map), or a "
            "retargeted CMU clip (.npz from tools/retarget_cmu.py)."
        ),
    ] = "gesture",
    joint_map: Annotated[
        Path | None,
        typer.Option(
            show_default=False,
            help="JSON {bvh joint: model joint} for a BVH motion (default: a map "
            "for CMU-style names).",
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed: the same seed gives the same sequence.")] = 0,
    view: Annotated[
        str, typer.Option(help="front, three-quarter, side, back, or degrees of turn.")
    ] = "front",
    framing: Annotated[str, typer.Option(help="full (whole body) or upper (hips up).")] = "full",
    size: Annotated[str, typer.Option(help="Image size WxH in pixels.")] = "640x360",
    fps: Annotated[float, typer.Option(help="Frame rate of the sequence.")] = 30.0,
    backgrounds: Annotated[
        Path | None,
        typer.Option(
            show_default=False,
            help="Folder of images to draw backgrounds from (default: procedural).",
        ),
    ] = None,
    noise: Annotated[
        float, typer.Option(help="Sensor noise in grey levels (0: clean, compact PNGs).")
    ] = 2.0,
    format: Annotated[
        FrameFormat,
        typer.Option(
            "--format",
            help="png or jpg: OUT/frames/NNNNNN.png|jpg (jpg: quality 95, "
            "small); mp4: OUT/video.mp4.",
        ),
    ] = FrameFormat.png,
    travel: Annotated[
        str,
        typer.Option(
            help="A travelling motion's root travel: keep (the person may leave the image), "
            "remove (on the spot), or pan (the camera turns to follow)."
        ),
    ] = "keep",
) -> SynthOptions:
    """The options of synth: one parameter per field of SynthOptions."""
    return SynthOptions(
        frames=frames,
        motion=motion,
        joint_map=joint_map,
        seed=seed,
        view=view,
        framing=framing,
        size=size,
        fps=fps,
        backgrounds=backgrounds,
        noise=noise,
        format=format,
        travel=travel,
    )


@handle_errors
@with_options(options=synth_options)
def synth(
    out: Annotated[
        Path, typer.Argument(help="Folder to write frames and gt.npz into.", show_default=False)
    ],
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")] = False,
    *,
    options: SynthOptions,
) -> None:
    """Render the body model in a motion over a background and write exact ground truth.

    Writes the frames, OUT/gt.npz (parameters, 3D joints and keypoints in camera coordinates,
    2D keypoints, camera) and OUT/camera.json for `monocap detect --intrinsics`.
    """
    done = run_synth(out, options, force=force)
    typer.echo(
        f"synth: {done.frames} frames ({done.motion}, view {options.view}, {options.framing}) "
        f"-> {done.written}; ground truth {done.ground_truth}",
        err=True,
    )


def register(app: typer.Typer) -> None:
    app.command("synth")(synth)
