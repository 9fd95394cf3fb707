"""``synth(out, SynthOptions(...))``: render a synthetic sequence with exact ground truth.

The library side of ``monocap synth`` (docs/eval.md): the body model in a motion over a
background, the frames, ``OUT/gt.npz`` and ``OUT/camera.json``. Written aside and moved in
with ``gt.npz`` last, so OUT never mixes two sequences and a folder without ``gt.npz`` is
an unfinished one.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

from monocap.errors import UsageError
from monocap.io.output import check_video, frame_files
from monocap.io.paths import existing


class FrameFormat(str, Enum):
    """How the frames are written: ``OUT/frames/NNNNNN.png|jpg`` or ``OUT/video.mp4``."""

    png = "png"
    jpg = "jpg"
    mp4 = "mp4"


def parse_size(text: str) -> tuple[int, int]:
    """``"640x360"`` -> (W, H) pixels; UsageError naming ``--size`` otherwise."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise UsageError(f"--size must look like 640x360, not {text!r}") from err
    return w, h


@dataclass(frozen=True)
class SynthOptions:
    """Every option of ``monocap synth`` but ``--force``, one field each, same name.

    ``motion``: ``gesture``, ``walk``, ``turn``, ``face``, a BVH file (``joint_map``: JSON
    ``{bvh joint: model joint}``, default a CMU-style map) or a retargeted clip ``.npz``;
    ``view``: ``front``, ``three-quarter``, ``side``, ``back`` or degrees; ``framing``
    ``full`` or ``upper``; ``size`` ``"WxH"`` pixels; ``noise`` grey levels; ``travel``
    ``keep``, ``remove`` or ``pan``. The rest is checked when :func:`synth` runs.
    """

    frames: int = 24
    motion: str = "gesture"
    joint_map: Path | None = None
    seed: int = 0
    view: str = "front"
    framing: str = "full"
    size: str = "640x360"
    fps: float = 30.0
    backgrounds: Path | None = None
    noise: float = 2.0
    format: FrameFormat = FrameFormat.png
    travel: str = "keep"

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "format", FrameFormat(self.format))
        except ValueError as err:
            raise UsageError(f"--format must be png, jpg or mp4, not {self.format!r}") from err


@dataclass(frozen=True)
class SynthSummary:
    """What :func:`synth` wrote: ``written`` the frames folder or video, ``ground_truth``
    ``OUT/gt.npz``; ``motion`` the motion's name; ``frames`` how many."""

    out: Path
    written: Path
    ground_truth: Path
    motion: str
    frames: int


def synth(
    out: str | Path, options: SynthOptions | None = None, *, force: bool = False
) -> SynthSummary:
    """Render the sequence ``options`` describe into ``out``; ``force`` replaces a sequence
    already there (only the files synth writes). Raises :class:`monocap.errors.UsageError`
    on bad options, other :class:`monocap.errors.MonocapError` on unreadable motions."""
    from monocap.body import load_body_model
    from monocap.evaluate.bvh import load_bvh_motion
    from monocap.evaluate.groundtruth import write_frames, write_gt
    from monocap.evaluate.synth import SynthSettings, ground_truth, prepare, render_frames

    o = options or SynthOptions()
    out = Path(out)
    if o.joint_map is not None:
        existing(o.joint_map, "joint map")  # checked even where no BVH will read it
    w, h = parse_size(o.size)
    suffix = Path(o.motion).suffix.lower()
    procedural = suffix not in (".bvh", ".npz")
    settings = SynthSettings(
        frames=o.frames,
        width=w,
        height=h,
        fps=o.fps,
        seed=o.seed,
        motion=o.motion if procedural else suffix[1:],
        view=o.view,
        framing=o.framing,
        backgrounds=None
        if o.backgrounds is None
        else existing(o.backgrounds, "--backgrounds", True),
        noise=o.noise,
        travel=o.travel,
    )
    settings.check()
    if (out / "gt.npz").exists() and not force:
        raise UsageError(f"{out} already holds a sequence (gt.npz); use --force to overwrite")
    model = load_body_model()
    if suffix == ".npz":
        from monocap.mocap.clipfile import load_retargeted
        from monocap.mocap.motion import retargeted_motion

        clip = load_retargeted(Path(o.motion))
        # The clip's root path is scaled to the shape the scene draws (monocap.mocap.motion).
        given = functools.partial(retargeted_motion, model, clip, n_frames=o.frames, fps=o.fps)
    else:
        given = (
            None
            if procedural
            else load_bvh_motion(model, Path(o.motion), o.joint_map, o.frames, o.fps)
        )
    prep = prepare(model, settings, given)
    check_replaceable(out)
    out.mkdir(parents=True, exist_ok=True)
    gt = ground_truth(model, prep)
    staging = Path(tempfile.mkdtemp(prefix=".synth.", suffix=".tmp", dir=out))
    try:
        written = write_frames(staging, render_frames(model, prep), o.format.value, o.fps, o.frames)
        if o.format is FrameFormat.mp4:
            check_video(written, o.frames, out / written.name)
        write_gt(staging, gt)
        written = publish(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return SynthSummary(out, written, out / "gt.npz", prep.motion.name, o.frames)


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
