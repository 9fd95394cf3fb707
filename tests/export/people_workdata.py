"""A work directory of fit results of two people (the person axis, docs/format.md), made from
the default body model: track 2 in every frame, track 5 (another motion, standing to the
right) from frame 2 on. Shared by tests/export and tests/viz."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from export_workdata import fit_record, known_params, make_work

from monocap.body.model import BodyModel, BodyParams
from monocap.io.workdir import WorkDir
from monocap.track.records import pack_fits

SEEDS = {2: 0, 5: 7}
ENTERS = {2: 0, 5: 2}
HEAD = ("schema_version", "stage", "frame_index", "fingerprint")


def person_params(model: BodyModel, person: int, i: int) -> BodyParams:
    p = known_params(model, i, SEEDS[person])
    return p.replace(t=p.t + np.array([0.5 if person == 5 else -0.2, 0.0, 0.0]))


def make_people_work(root: Path, model: BodyModel, n_frames: int = 6, fps: float = 25.0) -> WorkDir:
    work = make_work(root, n_frames=n_frames, fps=fps)
    for i in range(n_frames):
        ids = [p for p in sorted(SEEDS) if i >= ENTERS[p]]
        recs = [(p, fit_record(model, person_params(model, p, i), i)) for p in ids]
        packed = pack_fits([(p, {k: v for k, v in r.items() if k not in HEAD}) for p, r in recs])
        work.write_frame("fit", i, {**packed, **{k: recs[0][1][k] for k in HEAD}})
    return work
