"""``fit(work, FitOptions(...))``: the body model fitted to every frame's detections."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from monocap.errors import UsageError
from monocap.fit.pof_source import DEFAULT_POF_SOURCE, PofSource
from monocap.io.threads import blas_threads
from monocap.pipeline.context import context_for_work, frames_to_run, model_label
from monocap.pipeline.summary import StageSummary
from monocap.stage import Shard, run_stage

log = logging.getLogger(__name__)

__all__ = ["FitOptions", "KeypointDefs", "PofSource", "PosePrior", "Projection", "UpperBody", "fit"]


class Projection(str, Enum):
    """Camera model: full perspective with meta.json's intrinsics, or the paper's weak one."""

    perspective = "perspective"
    weak = "weak"


class UpperBody(str, Enum):
    """Assume torso and legs point straight down: auto = where no knee or ankle is seen."""

    auto = "auto"
    on = "on"
    off = "off"


class PosePrior(str, Enum):
    """The body pose prior: the anatomical Gaussian, the mixture learned from CMU motion
    capture (monocap.fit.pose_prior), or both."""

    anatomical = "anatomical"
    learned = "learned"
    both = "both"


class KeypointDefs(str, Enum):
    """Which points the 2D terms compare with the detections: the default detector's own
    keypoints on the model, learned (monocap.fit.detector_points), or the
    model's keypoints (for detections of another detector)."""

    detector = "detector"
    model = "model"


@dataclass(frozen=True)
class FitOptions:
    """Every option of ``monocap fit`` but the run controls (shard, force, quiet).

    One field per CLI option, same name (``--shape-frames`` is ``shape_frames``); docs/fit.md
    says what each does. ``model`` is ``"default"``, ``"adam"`` (with ``model_dir``) or a
    model ``.npz``; ``shape`` a ``shape.npz`` to reuse instead of estimating one; ``height``
    the subject's stature in metres when known (the shape is estimated at that stature).
    """

    shape: Path | None = None
    projection: Projection = Projection.perspective
    upper_body: UpperBody = UpperBody.auto
    shape_frames: int = 8
    shape_weight: float = 1000.0
    pose_prior: PosePrior = PosePrior.learned
    height: float | None = None
    pof_source: PofSource = PofSource(DEFAULT_POF_SOURCE)
    lifter_weight: float = 1.0
    keypoints: KeypointDefs = KeypointDefs.detector
    model: str = "default"
    model_dir: Path | None = None

    def __post_init__(self) -> None:
        # Plain strings are accepted and checked against the enums.
        for name, kind in (
            ("projection", Projection),
            ("upper_body", UpperBody),
            ("pose_prior", PosePrior),
            ("pof_source", PofSource),
            ("keypoints", KeypointDefs),
        ):
            try:
                object.__setattr__(self, name, kind(getattr(self, name)))
            except ValueError as err:
                choices = ", ".join(m.value for m in kind)
                raise UsageError(f"{name} must be one of {choices}") from err
        if self.shape_frames < 1:
            raise UsageError(f"--shape-frames must be at least 1, not {self.shape_frames}")
        if not self.shape_weight >= 0:
            raise UsageError(f"--shape-weight must be >= 0, not {self.shape_weight}")
        from monocap.fit.stature import HEIGHT_RANGE_M

        lo, hi = HEIGHT_RANGE_M
        if self.height is not None and not lo <= self.height <= hi:
            raise UsageError(f"--height must be between {lo} and {hi} metres, not {self.height}")
        if not self.lifter_weight >= 0:
            raise UsageError(f"--lifter-weight must be >= 0, not {self.lifter_weight}")


def fit(
    work: str | Path,
    options: FitOptions | None = None,
    *,
    shard: str | None = None,
    force: bool = False,
    progress: bool = False,
    on_settled: Callable[[int], None] | None = None,
) -> StageSummary:
    """Fit every detected frame of ``work`` into ``work/fit`` (resumes; docs/fit.md).

    The shape is estimated first on a spread of confident frames (``work/fit/shape.npz``)
    and then held fixed; each frame starts from the previous frame's fit when there is one.
    ``on_settled(index)`` is called as each frame's result or failure reaches the disk
    (``monocap run --jobs`` starts refine windows on it; see :func:`monocap.stage.run_stage`).
    """
    from monocap.body import load_body_model
    from monocap.fit.detector_points import load_detector_points
    from monocap.fit.frame import FitSettings
    from monocap.fit.model import KeypointModel
    from monocap.fit.sequence import (
        detected_frames,
        is_multi_work,
        prepare_person_shapes,
        prepare_shape,
    )
    from monocap.fit.stage import FitStage, SequenceShape
    from monocap.fit.stature import shape_centre
    from monocap.fit.terms import Weights

    t0 = time.perf_counter()
    o = options or FitOptions()
    Shard.parse(shard)  # a bad shard fails before shape.npz is written
    ctx = context_for_work(Path(work))
    detected_frames(ctx)  # fail early, and clearly, without detections
    body_model = load_body_model(o.model, o.model_dir)
    detector = load_detector_points(body_model) if o.keypoints is KeypointDefs.detector else None
    body = KeypointModel(body_model, detector=detector)
    fit_dir = ctx.work.stage_dir("fit")
    settings = FitSettings(
        projection=o.projection.value,
        upper_body=o.upper_body.value,
        weights=Weights(shape=o.shape_weight),
        pose_prior=o.pose_prior.value,
        height=o.height,
        pof_source=o.pof_source.value,
        lifter_weight=o.lifter_weight,
    )
    with blas_threads(1):  # one core's work (monocap.io.threads)
        multi = is_multi_work(ctx)
        # The other layout's shape files are stale (results on disk are current or absent);
        # removed once the shapes are read (--shape may name one of them).
        stale = ("shape.npz",) if multi else tuple(p.name for p in fit_dir.glob("shape_*.npz"))
        if multi:
            # Several people (detect --max-people): each tracked person its own shape.
            shapes = prepare_person_shapes(ctx, body, settings, o.shape, o.shape_frames, force)
            if shapes:
                first = shapes[min(shapes)]
            else:
                log.warning("no track is long enough to fit: every frame fails")
                first = SequenceShape(np.array(shape_centre(body.model, o.height)), "prior centre")
            stage = FitStage(body, model_label(o.model), first, settings, people=shapes)
        else:
            seq_shape = prepare_shape(ctx, body, settings, o.shape, o.shape_frames, force)
            stage = FitStage(body, model_label(o.model), seq_shape, settings)
        for name in stale:
            (fit_dir / name).unlink(missing_ok=True)
        indices = frames_to_run(ctx, shard)
        report = run_stage(
            stage, ctx, indices, force=force, progress=progress, on_settled=on_settled
        )
    return StageSummary.of(report, ctx.work.stage_dir(stage.name), time.perf_counter() - t0)
