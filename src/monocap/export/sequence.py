"""A stage's per-frame results as one sequence: frames present, gaps, arrays stacked ``(F, ...)``.

Reads ``WORK/<stage>/NNNNNN.npz`` (fit and refine share a layout, see docs/fit.md) for the
work directory's selected frames, optionally cut to a ``--frames A:B`` range. Export, render,
plot, report and eval all start here::

    seq = load_sequence(WorkDir(work), pick_stage(WorkDir(work), None), FrameRange(0, 100))
    seq.theta        # (F, J, 3) float64 radians
    seq.params(i)    # BodyParams of the i-th present frame
    seq.gaps         # selected frames in the range without a readable result
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from monocap.body.model import BodyParams
from monocap.errors import NoFrames, StageInputMissing, UsageError
from monocap.io.workdir import Freshness, WorkDir
from monocap.stage import format_ranges
from monocap.track.records import fit_person, is_multi

log = logging.getLogger(__name__)

# Stages whose files hold body-model parameters, in the order a default prefers them.
PARAM_STAGES: tuple[str, ...] = ("refine", "fit")
REQUIRED_FIELDS: tuple[str, ...] = ("theta", "t", "phi", "sigma")
# Fields that are the same in every frame (names, settings): kept once, from the first frame.
_CONSTANT_KINDS = ("U", "S")


@dataclass(frozen=True)
class FrameRange:
    """Source frame indices ``start <= i < stop``; None leaves that end open."""

    start: int | None = None
    stop: int | None = None

    def __contains__(self, index: int) -> bool:
        return (self.start is None or index >= self.start) and (
            self.stop is None or index < self.stop
        )

    def __str__(self) -> str:
        a = "" if self.start is None else str(self.start)
        b = "" if self.stop is None else str(self.stop)
        return f"{a}:{b}"


def parse_frame_range(text: str | None) -> FrameRange:
    """``"A:B"``, ``"A:"``, ``":B"`` or a single ``"A"`` (that frame only); None = all."""
    if text is None or text.strip() in ("", ":"):
        return FrameRange()
    parts = text.split(":")
    try:
        if len(parts) == 1:
            a = int(parts[0])
            return _checked(FrameRange(a, a + 1), text)
        if len(parts) == 2:
            a = int(parts[0]) if parts[0].strip() else None
            b = int(parts[1]) if parts[1].strip() else None
            return _checked(FrameRange(a, b), text)
    except ValueError as err:
        raise UsageError(f"--frames {text!r}: expected A:B with source frame indices") from err
    raise UsageError(f"--frames {text!r}: expected A:B with source frame indices")


def _checked(r: FrameRange, text: str) -> FrameRange:
    if (r.start is not None and r.start < 0) or (r.stop is not None and r.stop < 0):
        raise UsageError(f"--frames {text!r}: frame indices must be >= 0")
    if r.start is not None and r.stop is not None and r.stop <= r.start:
        raise UsageError(f"--frames {text!r}: the range is empty (B must exceed A)")
    return r


@dataclass(frozen=True)
class StageSequence:
    """One stage's results over a frame range.

    ``frames`` (F,) int64 source indices with a result, ascending; ``gaps`` the selected
    indices in the range without one (missing, failed or unreadable), ``failed`` the
    failure message of those that failed. ``arrays`` holds every field present in all
    frames with one shape, stacked to ``(F, ...)`` (strings too when they vary, e.g.
    refine_status); ``constants`` the string fields equal in every frame (joint_names,
    expr_names, keypoint_groups, projection, model, ...).
    """

    stage: str
    frames: np.ndarray
    gaps: tuple[int, ...]
    failed: dict[int, str]
    fps: float
    arrays: dict[str, np.ndarray]
    constants: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def theta(self) -> np.ndarray:
        """(F, J, 3) float64, radians axis-angle."""
        return self.arrays["theta"].astype(np.float64)

    @property
    def t(self) -> np.ndarray:
        """(F, 3) float64, metres, camera coordinates."""
        return self.arrays["t"].astype(np.float64)

    @property
    def phi(self) -> np.ndarray:
        """(F, S) float64 shape coefficients."""
        return self.arrays["phi"].astype(np.float64)

    @property
    def sigma(self) -> np.ndarray:
        """(F, E) float64 expression weights."""
        return self.arrays["sigma"].astype(np.float64)

    def field(self, name: str) -> np.ndarray | None:
        """A stacked field (F, ...) or None when not every frame has it."""
        return self.arrays.get(name)

    def names(self, name: str) -> tuple[str, ...]:
        """A string field as a tuple (empty when absent), e.g. ``names("joint_names")``."""
        arr = self.constants.get(name)
        return () if arr is None else tuple(str(s) for s in np.atleast_1d(arr))

    def params(self, i: int) -> BodyParams:
        """The body parameters of the ``i``-th present frame (position in ``frames``)."""
        return BodyParams(self.theta[i], self.t[i], self.phi[i], self.sigma[i])

    def shape(self) -> np.ndarray:
        """One shape (S,) for the whole sequence: the per-frame phi's median.

        Fit holds the shape fixed, so the frames agree; the median keeps a stray frame from
        moving a skeleton that exporters must keep constant.
        """
        phi = self.phi
        if len(phi) and np.ptp(phi, axis=0).max(initial=0.0) > 1e-6:
            log.info(
                "frames of %s disagree on the shape; using the per-component median", self.stage
            )
        return np.median(phi, axis=0)

    def gap_text(self) -> str:
        """The gaps as short ranges, e.g. ``"12-14, 20"`` (empty string when none)."""
        return format_ranges(self.gaps)


def pick_stage(work: WorkDir, requested: str | None) -> str:
    """The stage to read: ``requested``, or the latest one present (refine, then fit).

    Raises StageInputMissing naming what is missing and what is there.
    """
    present = [s for s in PARAM_STAGES if work.frame_indices(s)]
    have = ", ".join(s for s in work.stages() if work.frame_indices(s)) or "none"
    if requested is not None:
        if requested not in PARAM_STAGES:
            raise UsageError(f"--stage {requested!r}: choose one of {', '.join(PARAM_STAGES)}")
        if requested not in present:
            hint = f"monocap {requested} {work.root}"
            raise StageInputMissing(
                f"{work.root} has no {requested} results (stages with results: {have}); "
                f"run `{hint}` first" + ("" if not present else f" or pass --stage {present[0]}")
            )
        return requested
    if not present:
        raise StageInputMissing(
            f"{work.root} has neither refine nor fit results (stages with results: {have}); "
            f"run `monocap fit {work.root}` first"
        )
    return present[0]


def load_sequence(
    work: WorkDir,
    stage: str,
    frames: FrameRange | None = None,
    required: tuple[str, ...] = REQUIRED_FIELDS,
    person: int | None = None,
) -> StageSequence:
    """Read ``stage``'s results for the selected frames in ``frames`` (see the module doc).

    A frame file missing a ``required`` field counts as a gap. Raises NoFrames when no frame
    of the range has a result. ``person``: that track's results in records of several
    people (docs/multi.md; a frame without that person is a gap); None reads the flat
    fields (the one person, or the first of each frame).
    """
    meta = work.read_meta()
    rng = FrameRange() if frames is None else frames
    expected = [i for i in meta.selected() if i in rng]
    present = [i for i in work.frame_indices(stage) if i in rng]
    wanted = sorted(set(expected) | set(present))
    records: list[tuple[int, dict[str, np.ndarray]]] = []
    fresh = Freshness(work)
    for i in wanted:
        data = work.read_frame(stage, i)
        if data is None:
            continue
        if not fresh.current(stage, i):
            # Made from earlier results that changed since: not this capture any more.
            log.warning(
                "%s frame %d is out of date (its inputs changed); treated as a gap", stage, i
            )
            continue
        if person is not None:
            data = fit_person(data, person)
            if data is None:
                continue
        missing = [f for f in required if f not in data]
        if missing:
            log.warning("%s frame %d lacks %s; treated as a gap", stage, i, ", ".join(missing))
            continue
        records.append((i, data))
    records = _consistent(stage, records, required)
    got = {i for i, _ in records}
    gaps = tuple(i for i in wanted if i not in got)
    failed = {
        i: work.read_failure(stage, i) or "" for i in gaps if work.failed_path(stage, i).is_file()
    }
    if not records:
        who = "" if person is None else f" of person {person}"
        raise NoFrames(
            f"{work.root}/{stage} has no readable results{who} in the frames {rng} "
            f"({len(expected)} selected frames there)"
        )
    arrays, constants = _stack([d for _, d in records])
    return StageSequence(
        stage=stage,
        frames=np.asarray(sorted(got), np.int64),
        gaps=gaps,
        failed=failed,
        fps=meta.fps,
        arrays=arrays,
        constants=constants,
    )


def _consistent(
    stage: str, records: list[tuple[int, dict[str, np.ndarray]]], required: tuple[str, ...]
) -> list[tuple[int, dict[str, np.ndarray]]]:
    """The records whose ``required`` fields are finite numbers of the usual shape (the
    most common one); the others are damaged or foreign files, treated as gaps."""
    shapes = {}
    for name in required:
        seen = [d[name].shape for _, d in records if d[name].dtype.kind in "fiu"]
        shapes[name] = max(set(seen), key=seen.count) if seen else None
    kept = []
    for i, d in records:
        bad = [
            n
            for n in required
            if d[n].dtype.kind not in "fiu"
            or d[n].shape != shapes[n]
            or not np.isfinite(d[n]).all()
        ]
        if bad:
            log.warning("%s frame %d has unusable %s; treated as a gap", stage, i, ", ".join(bad))
            continue
        kept.append((i, d))
    return kept


def _stack(datas: list[dict[str, np.ndarray]]) -> tuple[dict, dict]:
    """Stack fields present in every frame with one shape; strings kept from the first."""
    arrays: dict[str, np.ndarray] = {}
    constants: dict[str, np.ndarray] = {}
    first = datas[0]
    for name, value in first.items():
        same_shape = all(name in d and d[name].shape == value.shape for d in datas)
        if value.dtype.kind in _CONSTANT_KINDS:
            # Names and settings repeat in every frame; per-frame labels (refine_status) vary.
            if all(name in d and np.array_equal(d[name], value) for d in datas):
                constants[name] = value
            elif same_shape:
                arrays[name] = np.stack([d[name] for d in datas])
            continue
        if same_shape:
            arrays[name] = np.stack([d[name] for d in datas])
        else:
            log.debug("field %s differs in shape between frames; not stacked", name)
    return arrays, constants


def sequence_people(
    work: WorkDir, stage: str, frames: FrameRange | None = None
) -> list[int] | None:
    """The track ids in ``stage``'s records of the selected frames in ``frames``, ascending;
    None when the records have no person axis (a one-person run, docs/multi.md)."""
    rng = FrameRange() if frames is None else frames
    ids: set[int] = set()
    multi = False
    for i in work.frame_indices(stage):
        if i not in rng:
            continue
        rec = work.read_frame(stage, i, ("person_ids",))
        if rec is not None and is_multi(rec):
            multi = True
            ids.update(int(p) for p in np.asarray(rec["person_ids"]).reshape(-1))
    return sorted(ids) if multi else None
