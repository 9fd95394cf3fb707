"""Per-person stages over records of several people (docs/multi.md, "refine").

:class:`PeopleStage` runs one inner stage per track id (each reading only its own person,
e.g. ``RefineStage(person=id)``) under one :func:`monocap.stage.run_stage` and writes one
record per frame holding everyone on the person axis (:func:`monocap.track.records.pack_fits`).
A person absent from a frame (its inner stage raises FrameError there) is left out of that
frame's record; the frame fails only when nobody is in it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from monocap.errors import FrameError
from monocap.stage import Stage, StageContext
from monocap.track.records import fit_persons, pack_fits

log = logging.getLogger(__name__)


def fitted_people(work_root: Path) -> list[int] | None:
    """The track ids fit fitted, from its per-person shape files (``fit/shape_<ID>.npz``,
    written before any frame, so every refine chunk, even one started while fit is still
    running, finds the same people); None for a one-person fit (docs/multi.md)."""
    ids = []
    for path in Path(work_root, "fit").glob("shape_*.npz"):
        tail = path.stem.removeprefix("shape_")
        if tail.isdigit():
            ids.append(int(tail))
    return sorted(ids) or None


class PeopleStage:
    """One stage's results for every person: inner stages by track id (module docstring)."""

    needs_frames = False

    def __init__(self, stages: Mapping[int, Stage], fields: tuple[str, ...]) -> None:
        if not stages:
            raise ValueError("PeopleStage needs at least one person")
        self.stages = dict(sorted(stages.items()))
        first = next(iter(self.stages.values()))
        self.name = first.name
        self.version = first.version
        self.needs_frames = first.needs_frames
        self.fields = fields

    def settings(self) -> dict[str, Any]:
        first = next(iter(self.stages.values()))
        return {**first.settings(), "people": list(self.stages)}

    def input_fingerprint(self, ctx: StageContext, index: int) -> str:
        return "|".join(
            f"{pid}:{s.input_fingerprint(ctx, index)}" for pid, s in self.stages.items()
        )

    def process(
        self,
        ctx: StageContext,
        index: int,
        image: np.ndarray | None,
        previous: dict[str, np.ndarray] | None,
    ) -> dict[str, Any]:
        before = {} if previous is None else dict(fit_persons(previous))
        out, why = [], []
        for pid, stage in self.stages.items():
            try:
                rec = stage.process(ctx, index, image, before.get(pid))
            except FrameError as err:
                why.append(f"person {pid}: {err}")
                continue
            out.append((pid, {k: np.asarray(v) for k, v in rec.items()}))
        if not out:
            raise FrameError(f"nobody to {self.name} in this frame ({'; '.join(why)})")
        return pack_fits(out, self.fields)
