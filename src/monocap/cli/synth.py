"""``monocap synth OUT``: render a synthetic sequence with exact ground truth (docs/eval.md)."""

from __future__ import annotations

import functools
import logging
import os
import shutil
import tempfile
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.errors import handle_errors
from monocap.errors import UsageError
from monocap.io.output import check_video, frame_files
from monocap.io.paths import existing

log = logging.getLogger(__name__)


class FrameFormat(str, Enum):
    png = "png"
    jpg = "jpg"
    mp4 = "mp4"


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise UsageError(f"--size must look like 640x360, not {text!r}") from err
    return w, h


@handle_errors
def synth(
    out: Annotated[
        Path, typer.Argument(help="Folder to write frames and gt.npz into.", show_default=False)
    ],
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
    fmt: Annotated[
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
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")] = False,
) -> None:
    """Render the body model in a motion over a background and write exact ground truth.

    Writes the frames, OUT/gt.npz (parameters, 3D joints and keypoints in camera coordinates,
    2D keypoints, camera) and OUT/camera.json for `monocap detect --intrinsics`.
    """
    from monocap.body import load_body_model
    from monocap.evaluate.bvh import load_bvh_motion
    from monocap.evaluate.groundtruth import write_frames, write_gt
    from monocap.evaluate.synth import SynthSettings, ground_truth, prepare, render_frames

    if joint_map is not None:
        existing(joint_map, "joint map")  # checked even where no BVH will read it
    w, h = _size(size)
    suffix = Path(motion).suffix.lower()
    procedural = suffix not in (".bvh", ".npz")
    settings = SynthSettings(
        frames=frames,
        width=w,
        height=h,
        fps=fps,
        seed=seed,
        motion=motion if procedural else suffix[1:],
        view=view,
        framing=framing,
        backgrounds=None if backgrounds is None else existing(backgrounds, "--backgrounds", True),
        noise=noise,
        travel=travel,
    )
    settings.check()
    if (out / "gt.npz").exists() and not force:
        raise UsageError(f"{out} already holds a sequence (gt.npz); use --force to overwrite")
    model = load_body_model()
    if suffix == ".npz":
        from monocap.mocap.clipfile import load_retargeted
        from monocap.mocap.motion import retargeted_motion

        clip = load_retargeted(Path(motion))
        # The clip's root path is scaled to the shape the scene draws (monocap.mocap.motion).
        given = functools.partial(retargeted_motion, model, clip, n_frames=frames, fps=fps)
    else:
        given = None if procedural else load_bvh_motion(model, Path(motion), joint_map, frames, fps)
    prep = prepare(model, settings, given)
    check_replaceable(out)
    out.mkdir(parents=True, exist_ok=True)
    gt = ground_truth(model, prep)
    # Written aside, then moved in with gt.npz last: OUT never mixes two sequences, and a
    # sequence without gt.npz is an unfinished one.
    staging = Path(tempfile.mkdtemp(prefix=".synth.", suffix=".tmp", dir=out))
    try:
        written = write_frames(staging, render_frames(model, prep), fmt.value, fps, frames)
        if fmt is FrameFormat.mp4:
            check_video(written, frames, out / written.name)
        write_gt(staging, gt)
        written = publish(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    typer.echo(
        f"synth: {frames} frames ({prep.motion.name}, view {view}, {framing}) -> "
        f"{written}; ground truth {out / 'gt.npz'}",
        err=True,
    )


# What a synth folder holds (docs/eval.md); --force replaces exactly these.
SYNTH_OUTPUTS = ("frames", "video.mp4", "camera.json", "gt.npz")
_FRAME_FILE = frame_files("png", "jpg")


def check_replaceable(out: Path) -> None:
    """UsageError when OUT/frames holds files synth did not write (nothing is replaced)."""
    folder = out / "frames"
    if folder.is_dir():
        foreign = [p.name for p in folder.iterdir() if not _FRAME_FILE(p.name)]
        if foreign:
            raise UsageError(
                f"{folder} holds files synth did not write ({', '.join(sorted(foreign)[:3])}); "
                "choose another OUT"
            )


def publish(staging: Path, out: Path) -> Path:
    """Move a finished sequence from ``staging`` into ``out``; returns its frames' path."""
    (out / "gt.npz").unlink(missing_ok=True)
    for name in SYNTH_OUTPUTS:
        old = out / name
        if old.is_dir():
            shutil.rmtree(old)
        else:
            old.unlink(missing_ok=True)
    written = out / "frames"
    for name in SYNTH_OUTPUTS:  # gt.npz last
        if (staging / name).exists():
            os.replace(staging / name, out / name)
            if name == "video.mp4":
                written = out / name
    return written


def register(app: typer.Typer) -> None:
    app.command("synth")(synth)
