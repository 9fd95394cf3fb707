"""``detect(source, work, DetectOptions(...))``: S, L maps and keypoints for every frame."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path

from monocap import skeleton
from monocap.errors import UsageError
from monocap.io.paths import existing
from monocap.pipeline.context import context_for_source, frames_to_run
from monocap.pipeline.summary import StageSummary
from monocap.stage import Shard, run_stage


@dataclass(frozen=True)
class DetectOptions:
    """Every option of ``monocap detect`` but the run controls (shard, force, quiet).

    One field per CLI option, same name (``--body-net`` is ``body_net``). Frame selection
    (``start``, ``end``, ``step``: source frame indices, ``end`` exclusive) and the camera
    (``focal`` pixels or an ``intrinsics`` JSON file; neither: a default guess) are written
    to the work directory's meta.json by the first detect.
    """

    start: int = 0
    end: int | None = None
    step: int = 1
    focal: float | None = None
    intrinsics: Path | None = None
    fps: float | None = None
    models_dir: Path | None = None
    body_net: Path | None = None
    body_card: Path | None = None
    hand_net: Path | None = None
    hand_card: Path | None = None
    debug_vis: bool = False
    max_pixels: int | None = None
    max_people: int = 1

    def __post_init__(self) -> None:
        if self.step < 1:
            raise UsageError(f"--step must be at least 1, not {self.step}")
        if self.max_people < 0:
            raise UsageError(f"--max-people must be 0 (everyone) or more, not {self.max_people}")
        for what in ("body", "hand"):
            if (getattr(self, f"{what}_net") is None) != (getattr(self, f"{what}_card") is None):
                raise UsageError(f"--{what}-net and --{what}-card go together")


def _plugin(net: Path | None, card: Path | None, keypoints: int, parts: int):
    from monocap.detect.card import NetworkCard
    from monocap.detect.networks import open_plugin_model
    from monocap.detect.stage import PlugIn

    if net is None or card is None:
        return None
    net = existing(net, "network")
    parsed = NetworkCard.load(card, keypoints, parts)
    digest = hashlib.sha256(Path(net).read_bytes()).hexdigest()[:16]
    model = open_plugin_model(net, parsed.layout)
    parsed.check_model(model.inputs, model.outputs, f"network {Path(net).name}")
    return PlugIn(model, parsed, f"{Path(net).name}:{digest}")


def detect(
    source: str | Path,
    work: str | Path,
    options: DetectOptions | None = None,
    *,
    shard: str | None = None,
    force: bool = False,
    progress: bool = False,
) -> StageSummary:
    """Detect every selected frame of ``source`` into ``work/detect`` (resumes; see
    docs/detect.md). ``shard`` ``"K/N"`` takes the K-th of N blocks of frames; ``force``
    redoes done frames and accepts another source. Raises :class:`monocap.errors.MonocapError`
    subclasses on bad input."""
    from monocap.detect.networks import DefaultNetworks, default_model_ids
    from monocap.detect.stage import DetectStage

    t0 = time.perf_counter()
    o = options or DetectOptions()
    Shard.parse(shard)  # a bad shard fails before meta.json is written
    body = _plugin(o.body_net, o.body_card, len(skeleton.BODY_KEYPOINTS), len(skeleton.BODY_PARTS))
    hand = _plugin(o.hand_net, o.hand_card, len(skeleton.HAND_KEYPOINTS), len(skeleton.HAND_PARTS))
    nets = DefaultNetworks.open(o.models_dir)
    ctx = context_for_source(
        str(source),
        Path(work),
        o.start,
        o.end,
        o.step,
        o.focal,
        o.intrinsics,
        o.fps,
        force,
        max_pixels=o.max_pixels,
    )
    stage = DetectStage(
        nets,
        body_plugin=body,
        hand_plugin=hand,
        debug_vis=o.debug_vis,
        model_ids=default_model_ids(o.models_dir),
        max_people=o.max_people,
    )
    report = run_stage(stage, ctx, frames_to_run(ctx, shard), force=force, progress=progress)
    return StageSummary.of(report, ctx.work.stage_dir(stage.name), time.perf_counter() - t0)
