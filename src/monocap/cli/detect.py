"""``monocap detect SOURCE --out WORK``: per-frame maps and measurements (docs/detect.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import (
    EndOpt,
    FocalOpt,
    ForceOpt,
    FpsOpt,
    IntrinsicsOpt,
    MaxPixelsOpt,
    ModelsDirOpt,
    OutOpt,
    QuietOpt,
    ShardOpt,
    SourceArg,
    StartOpt,
    StepOpt,
    finish,
    with_options,
)
from monocap.cli.errors import handle_errors
from monocap.pipeline import DetectOptions
from monocap.pipeline import detect as run_detect

NetOpt = Annotated[
    Path | None,
    typer.Option(
        show_default=False,
        help="ONNX network of the paper's kind (S and L maps); needs its card.",
    ),
]
CardOpt = Annotated[
    Path | None,
    typer.Option(
        show_default=False,
        help="JSON card of the plug-in network (docs/detect.md).",
    ),
]
MaxPeopleOpt = Annotated[
    int,
    typer.Option(
        help="People to detect and track (0: everyone); 1 is the one-person tracker "
        "(docs/multi.md).",
    ),
]
DebugVisOpt = Annotated[
    bool, typer.Option("--debug-vis", help="Also write WORK/detect/vis/NNNNNN.png overlays.")
]


def detect_options(
    start: StartOpt = 0,
    end: EndOpt = None,
    step: StepOpt = 1,
    focal: FocalOpt = None,
    intrinsics: IntrinsicsOpt = None,
    fps: FpsOpt = None,
    models_dir: ModelsDirOpt = None,
    body_net: NetOpt = None,
    body_card: CardOpt = None,
    hand_net: NetOpt = None,
    hand_card: CardOpt = None,
    debug_vis: DebugVisOpt = False,
    max_pixels: MaxPixelsOpt = None,
    max_people: MaxPeopleOpt = 1,
) -> DetectOptions:
    """The options of detect (and run): one parameter per field of DetectOptions."""
    return DetectOptions(
        start=start,
        end=end,
        step=step,
        focal=focal,
        intrinsics=intrinsics,
        fps=fps,
        models_dir=models_dir,
        body_net=body_net,
        body_card=body_card,
        hand_net=hand_net,
        hand_card=hand_card,
        debug_vis=debug_vis,
        max_pixels=max_pixels,
        max_people=max_people,
    )


@handle_errors
@with_options(options=detect_options)
def detect(
    source: SourceArg,
    out: OutOpt = Path("monocap-out"),
    shard: ShardOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    *,
    options: DetectOptions,
) -> None:
    """Find the person, hands and face in every frame; write S, L maps and keypoints."""
    summary = run_detect(source, out, options, shard=shard, force=force, progress=not quiet)
    finish(summary, quiet)


def register(app: typer.Typer) -> None:
    app.command("detect")(detect)
