"""The fit stage: ``WORK/detect/NNNNNN.npz`` in, ``WORK/fit/NNNNNN.npz`` out (docs/fit.md).

Implements :class:`monocap.stage.Stage`. The sequence's shape is fixed before the frames
run (``WORK/fit/shape.npz``, see :mod:`monocap.fit.shape`), so every frame depends only on
its own detections, the shape and, for the warm start, the previous frame's result.
"""

from __future__ import annotations

import hashlib
import logging
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from monocap.body.model import BodyParams
from monocap.errors import BadModelFile, FrameError, SourceNotFound
from monocap.fit.frame import FitSettings, fit_measurements
from monocap.fit.measurements import DETECT_FIELDS, Measurements, from_detect, has_person
from monocap.fit.model import KeypointModel, model_digest
from monocap.fit.pof_source import PofSource, WindowLifter, apply_source, load_lifter
from monocap.fit.pose_prior import prior_digest
from monocap.fit.shape import ShapeEstimate, check_phi
from monocap.fit.swaps import unswap
from monocap.io.npz import read_npz, write_npz
from monocap.io.workdir import SCHEMA_VERSION
from monocap.stage import FRAME_FAILURES, StageContext
from monocap.track.records import fit_persons, pack_fits
from monocap.track.visibility import multi_fields, visibility_settings, visible_people

log = logging.getLogger(__name__)

SHAPE_FILE = "shape.npz"


@dataclass(frozen=True)
class SequenceShape:
    """The shape every frame uses: ``phi`` (S,), where it came from, and a content hash."""

    phi: np.ndarray
    origin: str
    frames: tuple[int, ...] = ()

    @property
    def digest(self) -> str:
        return hashlib.sha256(np.asarray(self.phi, np.float32).tobytes()).hexdigest()[:16]


def shape_path(work_root: Path) -> Path:
    return Path(work_root) / "fit" / SHAPE_FILE


def write_shape(
    path: Path,
    shape: SequenceShape,
    model_name: str,
    estimate: ShapeEstimate | None = None,
    stature_m: float = float("nan"),
    height_m: float | None = None,
) -> None:
    """``shape.npz``: phi, the frames it was estimated on, origin, model, the shape's
    stature and the ``--height`` asked for (NaN: none) (docs/format.md)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_npz(
        path,
        {
            "schema_version": np.int64(SCHEMA_VERSION),
            "phi": np.asarray(shape.phi, np.float32),
            "frames": np.asarray(shape.frames, np.int64),
            "origin": np.asarray(shape.origin),
            "model": np.asarray(model_name),
            "cost": np.float64(np.nan if estimate is None else estimate.cost),
            "rounds": np.int64(0 if estimate is None else estimate.rounds),
            "stature_m": np.float64(stature_m),
            "height_m": np.float64(np.nan if height_m is None else height_m),
        },
    )


def read_shape(path: Path, n_shape: int) -> SequenceShape:
    """Read a ``shape.npz`` (ours, or any npz with a ``phi`` array of the model's size)."""
    path = Path(path)
    if not path.is_file():
        raise SourceNotFound(f"shape file not found: {path}")
    try:
        data = read_npz(path, ("phi", "frames", "origin"))
        phi = check_phi(data["phi"], n_shape, str(path))
    except (KeyError, ValueError, OSError) as err:
        raise BadModelFile(f"{path}: not a usable shape file ({err})") from err
    frames = tuple(int(i) for i in data.get("frames", np.zeros(0, np.int64)))
    origin = str(data["origin"]) if "origin" in data else f"file {path.name}"
    return SequenceShape(phi, origin, frames)


def stature_text(work_root: Path) -> str | None:
    """The sequence's fitted stature as one line for reports, e.g. ``1.72 m (estimated)``
    or ``1.80 m (--height 1.80)``; None without a shape file that records it."""
    try:
        data = read_npz(shape_path(work_root), ("stature_m", "height_m"))
    except (OSError, ValueError, zipfile.BadZipFile):
        return None
    got = float(data.get("stature_m", np.nan))
    if np.isnan(got):
        return None
    asked = float(data.get("height_m", np.nan))
    how = "estimated, prior centred on 1.70 m" if np.isnan(asked) else f"--height {asked:.2f}"
    return f"{got:.2f} m ({how})"


def _params_from(previous: dict[str, np.ndarray] | None, model: KeypointModel) -> BodyParams | None:
    """The previous frame's parameters, when it has usable ones for this model."""
    if previous is None or "theta" not in previous:
        return None
    theta = np.asarray(previous["theta"], np.float64)
    if theta.shape != (model.model.n_joints, 3) or not bool(previous.get("converged", True)):
        return None
    sigma = np.asarray(previous["sigma"], np.float64)
    if sigma.shape != (model.model.n_expr,):
        return None
    return BodyParams(
        theta, np.asarray(previous["t"], np.float64), np.asarray(previous["phi"], np.float64), sigma
    )


class FitStage:
    """Per-frame staged LM fit of the body model with the sequence's shape fixed."""

    name = "fit"
    # 2: keypoints outside the image no longer enter the 2D terms; 3: left/right swaps undone
    version = 3
    needs_frames = False

    def __init__(
        self,
        model: KeypointModel,
        model_name: str,
        shape: SequenceShape,
        fit_settings: FitSettings | None = None,
        people: Mapping[int, SequenceShape] | None = None,
    ) -> None:
        self.model = model
        # Several people (detect's person axis): each fitted track id's own shape; None is
        # the one-person fit of the records' flat fields (docs/multi.md).
        self.people = None if people is None else dict(sorted(people.items()))
        self.model_name = model_name
        # The model's content, not only its name, decides whether a frame is up to date.
        self.model_digest = model_digest(model.model)
        self.shape = shape
        self.fit_settings = FitSettings() if fit_settings is None else fit_settings
        self.lifter = window_lifter(self.fit_settings)

    def settings(self) -> dict[str, Any]:
        out = {
            "model": self.model_name,
            "model_digest": self.model_digest,
            "fit": self.fit_settings.to_dict(),
        }
        if self.lifter is not None:
            out["lifter_digest"] = self.lifter.digest
        if self.model.detector_digest is not None:
            out["detector_keypoints_digest"] = self.model.detector_digest
        prior = prior_digest(self.fit_settings.pose_prior)
        if prior is not None:
            out["prior_digest"] = prior
        if self.people is not None:
            out["people"] = visibility_settings()
        return out

    def input_fingerprint(self, ctx: StageContext, index: int) -> str:
        det = ctx.load("detect", index, ("fingerprint",))
        det_fp = "missing" if det is None else str(det["fingerprint"])
        cam = ctx.meta.camera
        camera = f"{cam.fx},{cam.fy},{cam.cx},{cam.cy}"
        out = f"detect={det_fp}|shape={self.shape.digest}|camera={camera}"
        if self.people is not None:
            # Who is fitted in this frame, each with their own shape.
            ids = ctx.load("detect", index, ("person_ids",)) or {}
            here = [int(i) for i in np.asarray(ids.get("person_ids", ())).reshape(-1)]
            out += "|people=" + ",".join(
                f"{i}:{self.people[i].digest}" for i in here if i in self.people
            )
        if self.lifter is not None:
            # The lifter reads the neighbouring frames' detections too.
            people = None if self.people is None else tuple(self.people)
            out += f"|window={self.lifter.fingerprint(ctx, index, people)}"
        return out

    def process(
        self,
        ctx: StageContext,
        index: int,
        image: np.ndarray | None,
        previous: dict[str, np.ndarray] | None,
    ) -> dict[str, Any]:
        if self.people is not None:
            return self._process_people(ctx, index, previous)
        rec = ctx.load("detect", index, DETECT_FIELDS)
        if rec is None:
            raise FrameError(f"no detect result for frame {index} (run monocap detect first)")
        meas = from_detect(rec)
        if not has_person(meas):
            raise FrameError("no person detected in this frame")
        meas = lifted_measurements(self.lifter, self.fit_settings, ctx, index, meas)
        record = self._fit_one(ctx, meas, self.shape.phi, previous)
        swapped = self.lifter is not None and self.lifter.swapped(ctx, index)
        record["lr_swapped"] = np.asarray(swapped)
        return record

    def _fit_one(
        self,
        ctx: StageContext,
        meas: Measurements,
        phi: np.ndarray,
        previous: dict[str, np.ndarray] | None,
    ) -> dict[str, Any]:
        """One person's fit record from its measurements, shape and previous record."""
        cam = ctx.meta.camera
        intr = (cam.fx, cam.fy, cam.cx, cam.cy)
        start = _params_from(previous, self.model)
        cost, stage_costs = None, None
        if start is not None and "term_values" in previous:
            cost = float(np.sum(previous["term_values"]))
        if start is not None and "stage_cost" in previous:
            stage_names = (str(n) for n in previous["stage_names"])
            stage_costs = dict(zip(stage_names, previous["stage_cost"].tolist(), strict=False))
        fit, problem, warm = fit_measurements(
            self.model,
            meas,
            intr,
            ctx.meta.image_size,
            phi,
            self.fit_settings,
            start,
            previous_cost=cost,
            previous_stage_costs=stage_costs,
        )
        record = frame_record(self.model, fit, problem, warm)
        # What refine needs to build the same frame problem (monocap.refine.stage).
        record["pof_source"] = np.asarray(self.fit_settings.pof_source)
        record["pose_prior"] = np.asarray(self.fit_settings.pose_prior)
        record["keypoint_defs"] = np.asarray(keypoint_kind(self.model))
        return record

    def _process_people(
        self, ctx: StageContext, index: int, previous: dict[str, np.ndarray] | None
    ) -> dict[str, Any]:
        """Every fitted person of the frame, each with its own shape, warm-started from its
        own previous fit, its occluded keypoints missing; one record on the person axis
        (monocap.track.records). A person whose fit fails is left out of the frame; the
        frame fails when nobody is fitted."""
        rec = ctx.load("detect", index, multi_fields(DETECT_FIELDS))
        if rec is None:
            raise FrameError(f"no detect result for frame {index} (run monocap detect first)")
        before = {} if previous is None else dict(fit_persons(previous))
        fits, why = [], []
        for pid, det in visible_people(rec):
            if pid not in self.people:
                continue
            try:
                meas = from_detect(det)
                if not has_person(meas):
                    why.append(f"person {pid}: too few visible keypoints")
                    continue
                meas = lifted_measurements(self.lifter, self.fit_settings, ctx, index, meas, pid)
                fit = self._fit_one(ctx, meas, self.people[pid].phi, before.get(pid))
                swapped = self.lifter is not None and self.lifter.swapped(ctx, index, pid)
                fit["lr_swapped"] = np.asarray(swapped)
                fits.append((pid, fit))
            except FRAME_FAILURES as err:
                log.warning("fit: frame %d, person %d failed: %s", index, pid, err)
                why.append(f"person {pid}: {err}")
        if not fits:
            detail = f" ({'; '.join(why)})" if why else ""
            raise FrameError(f"no person detected in this frame{detail}")
        return pack_fits(fits)


def keypoint_kind(model: KeypointModel) -> str:
    """What fit's 2D terms compared with the detections: ``"detector"`` (the default
    detector's own points on the model, monocap.fit.detector_points) or ``"model"``."""
    return "model" if model.detector_digest is None else "detector"


def window_lifter(settings: FitSettings) -> WindowLifter | None:
    """The lifter over the work directory's detections, unless the POFs are MediaPipe's."""
    if settings.pof_source == PofSource.mediapipe.value:
        return None
    return WindowLifter(load_lifter(), settings.lifter_weight)


def lifted_measurements(
    lifter: WindowLifter | None,
    settings: FitSettings,
    ctx: StageContext,
    index: int,
    meas: Measurements,
    person: int | None = None,
) -> Measurements:
    """Frame ``index``'s measurements with the body POFs of ``settings.pof_source``; the
    lifter follows track ``person`` in records of several people (None: the flat person).
    A frame whose left and right the detector swapped (:meth:`WindowLifter.swapped`) is
    relabelled first (:func:`monocap.fit.swaps.unswap`)."""
    if lifter is None:
        return meas
    if lifter.swapped(ctx, index, person):
        meas = unswap(meas)
    return apply_source(meas, lifter.orientations(ctx, index, person), settings.pof_source)


def frame_record(model: KeypointModel, fit, problem, warm: bool) -> dict[str, np.ndarray]:
    """The arrays of one ``WORK/fit/NNNNNN.npz`` (each documented in docs/fit.md)."""
    p = fit.params
    m = model.model
    groups = list(model.groups)
    starts = [model.slices[g].start for g in groups] + [model.slices[groups[-1]].stop]
    term_names = sorted(fit.terms)
    out = {
        "theta": np.asarray(p.theta, np.float32),
        "t": np.asarray(p.t, np.float32),
        "phi": np.asarray(p.phi, np.float32),
        "sigma": np.asarray(p.sigma, np.float32),
        "joint_names": np.asarray(m.joint_names),
        "expr_names": np.asarray(m.expr_names if m.expr_names else (), dtype=np.str_),
        "camera": np.asarray(problem.intrinsics, np.float64),
        "projection": np.asarray(problem.projection),
        "term_names": np.asarray(term_names),
        "term_values": np.asarray([fit.terms[n] for n in term_names], np.float64),
        "reproj_groups": np.asarray(groups),
        "reproj_px": np.asarray([fit.reprojection_px.get(g, np.nan) for g in groups], np.float32),
        "joints": np.asarray(model.joints(p), np.float32),
        "keypoints": np.asarray(fit.keypoints, np.float32),
        "keypoint_groups": np.asarray(groups),
        "keypoint_starts": np.asarray(starts, np.int64),
        "converged": np.asarray(fit.converged),
        "warm_start": np.asarray(warm),
        "upper_body_only": np.asarray(problem.upper_body),
        "box_px": np.float32(problem.box_px),
        "stage_names": np.asarray([s.name for s in fit.stages]),
        "stage_nfev": np.asarray([s.nfev for s in fit.stages], np.int64),
        "stage_cost": np.asarray([s.cost for s in fit.stages], np.float64),
        "model": np.asarray(m.name),
    }
    if model.detector and fit.compared_keypoints is not None:
        # The points the 2D terms compared, where they are not the model's (docs/format.md).
        out["compared_keypoints"] = np.asarray(fit.compared_keypoints, np.float32)
    return out
