"""``monocap detect SOURCE --out WORK``: per-frame maps and measurements (docs/detect.md)."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import (
    EndOpt,
    FocalOpt,
    ForceOpt,
    FpsOpt,
    IntrinsicsOpt,
    ModelsDirOpt,
    OutOpt,
    QuietOpt,
    ShardOpt,
    SourceArg,
    StartOpt,
    StepOpt,
    context_for_source,
    run_and_summarise,
)
from monocap.cli.errors import handle_errors
from monocap.errors import UsageError

NetOpt = Annotated[
    Path | None,
    typer.Option(
        exists=True,
        dir_okay=False,
        show_default=False,
        help="ONNX network of the paper's kind (S and L maps); needs its card.",
    ),
]
CardOpt = Annotated[
    Path | None,
    typer.Option(
        exists=True,
        dir_okay=False,
        show_default=False,
        help="JSON card of the plug-in network (docs/detect.md).",
    ),
]


def _plugin(net: Path | None, card: Path | None, what: str, keypoints: int, parts: int):
    from monocap.detect.card import NetworkCard
    from monocap.detect.networks import open_plugin_model
    from monocap.detect.stage import PlugIn

    if net is None and card is None:
        return None
    if net is None or card is None:
        raise UsageError(f"--{what}-net and --{what}-card go together")
    parsed = NetworkCard.load(card, keypoints, parts)
    digest = hashlib.sha256(net.read_bytes()).hexdigest()[:16]
    return PlugIn(open_plugin_model(net, parsed.layout), parsed, f"{net.name}:{digest}")


@handle_errors
def detect(
    source: SourceArg,
    out: OutOpt = Path("monocap-out"),
    start: StartOpt = 0,
    end: EndOpt = None,
    step: StepOpt = 1,
    shard: ShardOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    focal: FocalOpt = None,
    intrinsics: IntrinsicsOpt = None,
    fps: FpsOpt = None,
    models_dir: ModelsDirOpt = None,
    body_net: NetOpt = None,
    body_card: CardOpt = None,
    hand_net: NetOpt = None,
    hand_card: CardOpt = None,
    debug_vis: Annotated[
        bool, typer.Option("--debug-vis", help="Also write WORK/detect/vis/NNNNNN.png overlays.")
    ] = False,
) -> None:
    """Find the person, hands and face in every frame; write S, L maps and keypoints."""
    from monocap import skeleton
    from monocap.detect.networks import DefaultNetworks, default_model_ids
    from monocap.detect.stage import DetectStage

    if step < 1:
        raise UsageError(f"--step must be at least 1, not {step}")
    body = _plugin(
        body_net, body_card, "body", len(skeleton.BODY_KEYPOINTS), len(skeleton.BODY_PARTS)
    )
    hand = _plugin(
        hand_net, hand_card, "hand", len(skeleton.HAND_KEYPOINTS), len(skeleton.HAND_PARTS)
    )
    nets = DefaultNetworks.open(models_dir)
    ctx = context_for_source(source, out, start, end, step, focal, intrinsics, fps, force)
    stage = DetectStage(
        nets,
        body_plugin=body,
        hand_plugin=hand,
        debug_vis=debug_vis,
        model_ids=default_model_ids(models_dir),
    )
    report = run_and_summarise(stage, ctx, shard, force, quiet)
    if report.failed and report.computed == 0 and report.skipped == 0:
        raise typer.Exit(code=13)


def register(app: typer.Typer) -> None:
    app.command("detect")(detect)
