"""The sequence's shape before the per-frame fits: reuse, read ``--shape``, or estimate."""

from __future__ import annotations

import logging
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from monocap.errors import FrameError, StageInputMissing
from monocap.fit.frame import FitSettings
from monocap.fit.measurements import DETECT_FIELDS, Measurements, from_detect, has_person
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
from monocap.track.visibility import multi_fields, visible_people

log = logging.getLogger(__name__)

DEFAULT_SHAPE_FRAMES = 8
# With several people, a track seen in fewer frames than this is not fitted (a false
# detection, or a passer-by too briefly seen to fit): docs/multi.md.
MIN_TRACK_FRAMES = 5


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

    def measure() -> dict[int, Measurements]:
        meas = {}
        for i in detected_frames(ctx):
            rec = ctx.load("detect", i, DETECT_FIELDS)
            if rec is None:
                continue
            try:
                meas[i] = from_detect(rec)
            except FrameError as err:
                log.warning("shape: frame %d left out: %s", i, err)
        return meas

    out = shape_path(ctx.work.root)
    return _shape_at(out, ctx, model, settings, shape_file, n_frames, force, measure, None)


def _shape_at(
    out: Path,
    ctx: StageContext,
    model: KeypointModel,
    settings: FitSettings,
    shape_file: Path | None,
    n_frames: int,
    force: bool,
    measure: Callable[[], dict[int, Measurements]],
    person: int | None,
) -> SequenceShape:
    """One person's shape file ``out`` (:func:`prepare_shape`); ``measure()`` gives that
    person's measurements per frame, read only when the shape is estimated; ``person`` is
    the track id the lifter follows (None: the flat person)."""
    n_shape = model.model.n_shape
    if shape_file is not None:
        given = read_shape(shape_file, n_shape)
        shape = SequenceShape(given.phi, f"--shape {Path(shape_file).name}", given.frames)
        write_shape(out, shape, model.model.name, None, *_stature(model, shape, settings))
        return read_shape(out, n_shape)
    if out.is_file() and not force and _same_height(out, settings.height):
        return read_shape(out, n_shape)
    conf: dict[int, float] = {}
    meas = {}
    for i, m in measure().items():
        if has_person(m):
            meas[i] = m
            conf[i] = m.total_confidence()
    chosen = spread_frames(conf, n_frames)
    lifter = window_lifter(settings)
    for i in chosen:
        meas[i] = lifted_measurements(lifter, settings, ctx, i, meas[i], person)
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
    origin = f"estimated on {len(chosen)} frames"
    if est.fallback:
        origin = f"prior centre ({est.fallback})"
    shape = SequenceShape(est.phi, origin, est.frames)
    write_shape(out, shape, model.model.name, est, *_stature(model, shape, settings))
    # Read back: every run, fresh or resumed, then fits with the file's (float32) phi.
    return read_shape(out, n_shape)


def person_shape_path(work_root: Path, person: int) -> Path:
    """``WORK/fit/shape_<ID>.npz``: track ``person``'s shape in a run of several people."""
    return Path(work_root) / "fit" / f"shape_{int(person)}.npz"


def is_multi_work(ctx: StageContext) -> bool:
    """Whether the work directory's detections have the person axis (``--max-people`` other
    than 1): decided by the first selected frame with a readable detect result."""
    for i in detected_frames(ctx):
        rec = ctx.load("detect", i, ("person_ids", "fingerprint"))
        if rec is not None:
            return "person_ids" in rec
    return False


def fitted_people(ctx: StageContext, min_frames: int = MIN_TRACK_FRAMES) -> dict[int, list[int]]:
    """``{track id: selected frames it is in}`` of the tracks fit fits: those seen in at
    least ``min(min_frames, longest track's frames)`` frames (shorter ones are taken for
    false detections), over every selected frame, so each shard finds the same people."""
    frames: dict[int, list[int]] = {}
    for i in detected_frames(ctx):
        rec = ctx.load("detect", i, ("person_ids",))
        if rec is None or "person_ids" not in rec:
            continue
        for pid in np.asarray(rec["person_ids"]).reshape(-1):
            frames.setdefault(int(pid), []).append(i)
    if not frames:
        return {}
    need = min(min_frames, max(len(v) for v in frames.values()))
    return {pid: v for pid, v in sorted(frames.items()) if len(v) >= need}


def prepare_person_shapes(
    ctx: StageContext,
    model: KeypointModel,
    settings: FitSettings,
    shape_file: Path | None = None,
    n_frames: int = DEFAULT_SHAPE_FRAMES,
    force: bool = False,
    min_frames: int = MIN_TRACK_FRAMES,
) -> dict[int, SequenceShape]:
    """Each fitted track's own shape (:func:`fitted_people`), ``WORK/fit/shape_<ID>.npz``,
    estimated like :func:`prepare_shape` on that person's frames with its occluded
    keypoints missing (``shape_file``: everyone's). Shape files of tracks no longer fitted
    are removed. Empty when no track is long enough."""
    people = fitted_people(ctx, min_frames)
    root = ctx.work.root
    for stale in sorted((root / "fit").glob("shape_*.npz")):
        pid = stale.stem.removeprefix("shape_")
        if not (pid.isdigit() and int(pid) in people):
            stale.unlink(missing_ok=True)
    cache: dict[int, dict[int, dict[str, np.ndarray]]] = {}

    def read_all() -> dict[int, dict[int, dict[str, np.ndarray]]]:
        # Every frame read once for all people: frame -> track id -> visible fields.
        if not cache:
            for i in detected_frames(ctx):
                rec = ctx.load("detect", i, multi_fields(DETECT_FIELDS))
                if rec is not None:
                    cache[i] = dict(visible_people(rec))
        return cache

    shapes = {}
    for pid, frames in people.items():

        def measure(pid: int = pid, frames: list[int] = frames) -> dict[int, Measurements]:
            seen = read_all()
            meas = {}
            for i in frames:
                det = seen.get(i, {}).get(pid)
                if det is None:
                    continue
                try:
                    meas[i] = from_detect(det)
                except FrameError as err:
                    log.warning("shape of person %d: frame %d left out: %s", pid, i, err)
            return meas

        out = person_shape_path(root, pid)
        shapes[pid] = _shape_at(
            out, ctx, model, settings, shape_file, n_frames, force, measure, pid
        )
    return shapes
