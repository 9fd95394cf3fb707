"""refine of records of several people: one refine per track, everyone in one record, each
person's result the one-person refine of that person."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from monocap.detect.people import Lost, pack
from monocap.detect.record import FrameDetection
from monocap.fit.measurements import DETECT_FIELDS
from monocap.fit.stage import SequenceShape, write_shape
from monocap.io.workdir import WorkDir
from monocap.pipeline import RefineOptions, refine
from monocap.track.records import fit_person, fit_persons, pack_fits
from synthetic_work import make_work

N = 6
HEAD = ("schema_version", "frame_index", "stage", "fingerprint")


def _as_people(work: WorkDir) -> None:
    """The work directory's one person as tracks 4 and 6 (6 only in frames 0-3)."""
    empty = FrameDetection.empty(people=2).to_record()
    phi = work.read_frame("fit", 0)["phi"]
    for pid in (4, 6):  # what fit of several people writes first: the people it fits
        write_shape(work.root / "fit" / f"shape_{pid}.npz", SequenceShape(phi, "test"), "default")
    for f in range(N):
        det = work.read_frame("detect", f)
        person = {**empty, **{k: det[k] for k in DETECT_FIELDS if k in det}}
        person["presence"] = np.float32(0.9)
        ids = [4, 6] if f < 4 else [4]
        rec = pack([(i, person) for i in ids], empty, Lost.none(), 7)
        work.write_frame("detect", f, {**rec, **{k: det[k] for k in HEAD}})
        fit = work.read_frame("fit", f)
        one = {k: v for k, v in fit.items() if k not in HEAD}
        packed = pack_fits([(i, one) for i in ids])
        work.write_frame("fit", f, {**packed, **{k: fit[k] for k in HEAD}})


@pytest.fixture(scope="module")
def works(tmp_path_factory):
    root = tmp_path_factory.mktemp("refinepeople")
    work, *_ = make_work(root / "one", n=N, seed=3)
    shutil.copytree(root / "one", root / "two", symlinks=True)
    two = WorkDir(root / "two" / "work")
    _as_people(two)
    opts = RefineOptions(chunk=8, overlap=2, vertices=200, segmentation=False)
    refine(work.root, opts)
    refine(two.root, opts)
    return work, two


def test_every_person_refined_as_alone(works):
    one, two = works
    for f in range(N):
        alone = one.read_frame("refine", f)
        rec = two.read_frame("refine", f)
        assert rec["person_ids"].tolist() == ([4, 6] if f < 4 else [4])
        people = dict(fit_persons(rec))
        # Track 4 is the one person in every frame: its refine is the one-person refine.
        for k in ("theta", "t", "joints", "refine_status", "n_tracked", "refine_window"):
            np.testing.assert_array_equal(people[4][k], alone[k], err_msg=f"{f} {k}")
        if f < 4:  # track 6, the same person in frames 0-3 only: a shorter window of its own
            assert str(people[6]["refine_status"]) != "fallback"
            assert np.linalg.norm(people[6]["joints"] - alone["joints"], axis=1).mean() < 0.03
        assert fit_person(rec, 6 if f >= 4 else 5) is None
