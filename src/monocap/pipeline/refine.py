"""``refine(work, RefineOptions(...))``: temporal refinement by texture consistency."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from monocap.errors import StageInputMissing, UsageError
from monocap.pipeline.context import context_for_work, model_label
from monocap.pipeline.summary import StageSummary
from monocap.stage import Shard, run_stage


@dataclass(frozen=True)
class RefineOptions:
    """Every option of ``monocap refine`` but the run controls (shard, force, quiet).

    One field per CLI option, same name; docs/refine.md says what each does. ``chunk``
    restarts the recursion every CHUNK frames (0: never), ``overlap`` frames are blended at
    each seam, ``vertices`` surface vertices are tracked by optical flow.
    """

    chunk: int = 0
    overlap: int = 5
    vertices: int = 1500
    model: str = "default"
    model_dir: Path | None = None

    def __post_init__(self) -> None:
        if self.chunk < 0 or self.overlap < 0 or self.vertices < 10:
            raise UsageError("--chunk and --overlap must be >= 0 and --vertices >= 10")
        if self.chunk and self.overlap >= self.chunk:
            raise UsageError(
                f"--overlap ({self.overlap}) must be smaller than --chunk ({self.chunk})"
            )


def refine(
    work: str | Path,
    options: RefineOptions | None = None,
    *,
    shard: str | None = None,
    force: bool = False,
    progress: bool = False,
) -> StageSummary:
    """Track each frame's textured mesh into the next with optical flow (docs/refine.md).

    Reads the frames, ``work/fit`` and ``work/detect``; writes ``work/refine`` with fit's
    layout. Frames whose tracking fails keep their fit result, flagged, and restart the
    recursion.
    """
    from monocap.body import load_body_model
    from monocap.fit.model import KeypointModel
    from monocap.refine.stage import Chunking, RefineStage
    from monocap.refine.tracking import RefineSettings

    t0 = time.perf_counter()
    o = options or RefineOptions()
    ctx = context_for_work(Path(work), needs_frames=True)
    if not ctx.work.frame_indices("fit"):
        raise StageInputMissing(f"{work} has no fit results; run `monocap fit` first")
    selected = ctx.meta.selected()
    chunking = Chunking(o.chunk, o.overlap if o.chunk else 0)
    kmodel = KeypointModel(load_body_model(o.model, o.model_dir))
    stage = RefineStage(
        kmodel, model_label(o.model), RefineSettings(n_vertices=o.vertices), chunking, selected
    )
    indices = chunking.shard_blocks(selected, Shard.parse(shard))
    report = run_stage(stage, ctx, indices, force=force, progress=progress)
    return StageSummary.of(report, ctx.work.stage_dir(stage.name), time.perf_counter() - t0)
