"""``refine(work, RefineOptions(...))``: temporal refinement by texture consistency."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from monocap.errors import StageInputMissing, UsageError
from monocap.io.threads import blas_threads
from monocap.pipeline.context import context_for_work, model_label
from monocap.pipeline.people import PeopleStage, fitted_people
from monocap.pipeline.summary import StageSummary
from monocap.stage import Shard, run_stage

if TYPE_CHECKING:
    from monocap.refine.stage import RefineStage


@dataclass(frozen=True)
class RefineOptions:
    """Every option of ``monocap refine`` but the run controls (shard, force, quiet).

    One field per CLI option, same name; docs/refine.md says what each does. ``chunk``
    frames are solved as one window with ``overlap`` frames of context on either side
    (chunks can run as separate jobs and give the files of one run), ``vertices`` surface
    vertices carry the texture-consistency term, ``segmentation`` takes texture only where
    ``selfie_segmentation`` (in ``models_dir``) sees the person, ``smoothness`` scales the
    acceleration weights (1: the tuned default).
    """

    chunk: int = 32
    overlap: int = 8
    vertices: int = 800
    segmentation: bool = True
    smoothness: float = 1.0
    model: str = "default"
    model_dir: Path | None = None
    models_dir: Path | None = None

    def __post_init__(self) -> None:
        if self.chunk < 1 or self.overlap < 0 or self.vertices < 10:
            raise UsageError("--chunk must be >= 1, --overlap >= 0 and --vertices >= 10")
        if not self.smoothness > 0:
            raise UsageError(f"--smoothness must be > 0, got {self.smoothness}")
        if self.overlap >= self.chunk:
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
    session: RefineSession | None = None,
) -> StageSummary:
    """Smooth motion that stays on the person, window by window (docs/refine.md).

    Reads the frames, ``work/fit`` and ``work/detect``; writes ``work/refine`` with fit's
    layout. ``session`` (the same work directory and options) carries the stage from one
    call to the next: a worker of ``monocap run --jobs`` keeps what one chunk read and
    computed for the next (:mod:`monocap.pipeline.parallel`); the files are the same.
    """
    t0 = time.perf_counter()
    if session is None:
        session = RefineSession(work, options)
    ctx, stage = session.ctx, session.stage
    indices = session.chunking.shard_blocks(ctx.meta.selected(), Shard.parse(shard))
    with blas_threads(1):  # one core's work (monocap.io.threads)
        report = run_stage(stage, ctx, indices, force=force, progress=progress)
    return StageSummary.of(report, ctx.work.stage_dir(stage.name), time.perf_counter() - t0)


class RefineSession:
    """A work directory opened for refine: its context and the refine stage (for several
    people, one per track), built once and kept by the caller between chunks."""

    def __init__(self, work: str | Path, options: RefineOptions | None = None) -> None:
        from monocap.body import load_body_model
        from monocap.fit.detector_points import load_detector_points
        from monocap.fit.model import KeypointModel
        from monocap.refine.settings import RefineSettings
        from monocap.refine.stage import Chunking, RefineStage
        from monocap.refine.window import WindowWeights
        from monocap.track.records import REFINE_PERSON_FIELDS

        o = options or RefineOptions()
        ctx = context_for_work(Path(work), needs_frames=True)
        fitted = ctx.work.frame_indices("fit")
        if not fitted:
            raise StageInputMissing(f"{work} has no fit results; run `monocap fit` first")
        selected = ctx.meta.selected()
        w = WindowWeights()
        settings = RefineSettings(
            chunk=o.chunk,
            overlap=o.overlap,
            n_vertices=o.vertices,
            segmentation=o.segmentation,
            weights=replace(
                w,
                accel_rot=w.accel_rot * o.smoothness,
                accel_root=w.accel_root * o.smoothness,
                accel_points=w.accel_points * o.smoothness,
            ),
        )
        body_model = load_body_model(o.model, o.model_dir)
        # The points fit's 2D terms compared with the detections (its records' `keypoint_defs`;
        # records older than the field compared the model's own).
        first = ctx.work.read_frame("fit", fitted[0], ("keypoint_defs",))
        detector = None
        if first is not None and str(first.get("keypoint_defs", "model")) == "detector":
            detector = load_detector_points(body_model)
        kmodel = KeypointModel(body_model, detector=detector)
        label = model_label(o.model)
        self.ctx = ctx
        self.chunking = Chunking(o.chunk, o.overlap)
        self.stages = {None: RefineStage(kmodel, label, settings, selected, o.models_dir)}
        self.stage: RefineStage | PeopleStage = self.stages[None]
        people = fitted_people(ctx.work.root)
        if people:
            # Several people (docs/multi.md): one refine per track, everyone in one record.
            self.stages = {
                pid: RefineStage(kmodel, label, settings, selected, o.models_dir, person=pid)
                for pid in people
            }
            self.stage = PeopleStage(self.stages, REFINE_PERSON_FIELDS)

    def prepare(self, indices: list[int]) -> None:
        """Each person's inputs of these frames computed ahead (RefineStage.prepare)."""
        with blas_threads(1):
            for stage in self.stages.values():
                stage.prepare(self.ctx, indices)
