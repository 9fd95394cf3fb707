"""The sequence's shape before the per-frame fits: reuse, read ``--shape``, or estimate."""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path

import numpy as np

from monocap.errors import FrameError, StageInputMissing
from monocap.fit.frame import FitSettings
from monocap.fit.measurements import DETECT_FIELDS, from_detect, has_person
from monocap.fit.model import KeypointModel
from monocap.fit.shape import check_phi, estimate_shape, spread_frames
from monocap.fit.stage import (
    SequenceShape,
    lifted_measurements,
    read_shape,
    shape_path,
    window_lifter,
    write_shape,
)
from monocap.fit.stature import shape_centre, stature
from monocap.io.npz import read_npz
from monocap.stage import FRAME_FAILURES, StageContext

log = logging.getLogger(__name__)

DEFAULT_SHAPE_FRAMES = 8


def detected_frames(ctx: StageContext) -> list[int]:
    """The selected frames that have a detect result; StageInputMissing when none do."""
    have = set(ctx.work.frame_indices("detect"))
    frames = [i for i in ctx.meta.selected() if i in have]
    if not frames:
        raise StageInputMissing(f"{ctx.work.root} has no detect results: run monocap detect")
    return frames


def _stature(
    model: KeypointModel, shape: SequenceShape, settings: FitSettings
) -> tuple[float, float | None]:
    """The shape's stature (metres) and the height asked for, for ``shape.npz``."""
    return stature(model.model, shape.phi), settings.height


def _same_height(path: Path, height: float | None) -> bool:
    """Whether the shape file was estimated for this ``--height`` (a file from before the
    field existed counts as estimated without one)."""
    try:
        got = float(read_npz(path, ("height_m",)).get("height_m", np.nan))
    except (OSError, ValueError, zipfile.BadZipFile):
        return True  # read_shape reports what is wrong with it
    if height is None:
        return bool(np.isnan(got))
    return bool(abs(got - height) < 1e-6)


def prepare_shape(
    ctx: StageContext,
    model: KeypointModel,
    settings: FitSettings,
    shape_file: Path | None = None,
    n_frames: int = DEFAULT_SHAPE_FRAMES,
    force: bool = False,
) -> SequenceShape:
    """The shape for this work directory, written to ``WORK/fit/shape.npz``.

    ``shape_file`` (``--shape``) wins; otherwise an existing ``shape.npz`` is reused unless
    ``force``; otherwise phi is estimated on ``n_frames`` spread, confident frames.
    """
    out = shape_path(ctx.work.root)
    n_shape = model.model.n_shape
    if shape_file is not None:
        given = read_shape(shape_file, n_shape)
        shape = SequenceShape(given.phi, f"--shape {Path(shape_file).name}", given.frames)
        write_shape(out, shape, model.model.name, None, *_stature(model, shape, settings))
        return read_shape(out, n_shape)
    if out.is_file() and not force and _same_height(out, settings.height):
        return read_shape(out, n_shape)
    frames = detected_frames(ctx)
    conf: dict[int, float] = {}
    meas = {}
    for i in frames:
        rec = ctx.load("detect", i, DETECT_FIELDS)
        if rec is None:
            continue
        try:
            m = from_detect(rec)
        except FrameError as err:
            log.warning("shape: frame %d left out: %s", i, err)
            continue
        if has_person(m):
            meas[i] = m
            conf[i] = m.total_confidence()
    chosen = spread_frames(conf, n_frames)
    lifter = window_lifter(settings)
    for i in chosen:
        meas[i] = lifted_measurements(lifter, settings, ctx, i, meas[i])
    if not chosen:
        log.warning("no frame shows a person: using the prior's centre shape")
        centre = np.array(shape_centre(model.model, settings.height))
        shape = SequenceShape(centre, "prior centre (no person seen)", ())
        write_shape(out, shape, model.model.name, None, *_stature(model, shape, settings))
        return read_shape(out, n_shape)
    cam = ctx.meta.camera
    why = None
    try:
        est = estimate_shape(
            model,
            {i: meas[i] for i in chosen},
            (cam.fx, cam.fy, cam.cx, cam.cy),
            ctx.meta.image_size,
            settings,
        )
    except FRAME_FAILURES as err:
        why = str(err)
    else:
        try:
            check_phi(est.phi, n_shape, "the estimated shape")
        except ValueError as err:  # wild detections pulled it out of any human shape
            why = str(err)
    if why is not None:
        log.warning("shape estimation failed (%s): using the prior's centre shape", why)
        centre = np.array(shape_centre(model.model, settings.height))
        shape = SequenceShape(centre, "prior centre (estimation failed)", ())
        write_shape(out, shape, model.model.name, None, *_stature(model, shape, settings))
        return read_shape(out, n_shape)
    shape = SequenceShape(est.phi, f"estimated on {len(chosen)} frames", est.frames)
    write_shape(out, shape, model.model.name, est, *_stature(model, shape, settings))
    # Read back: every run, fresh or resumed, then fits with the file's (float32) phi.
    return read_shape(out, n_shape)
