"""Per-frame result files (WORK/<stage>/NNNNNN.npz, .failed.json) broken on disk."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from monocap.io.workdir import WorkDir

from .conftest import TOY
from .fuzzlib import (
    array_mutants,
    assert_clean_failure,
    assert_no_traceback,
    broken_bytes,
    flipped_bytes,
    invoke,
    snapshot,
    write_npz_plain,
)


def status_counts(work: Path) -> tuple[int, list[str]]:
    res = invoke("status", work)
    assert_no_traceback(res)
    line = next(ln for ln in res.output.splitlines() if ln.startswith("toy"))
    return res.exit_code, line.split()[1:]


def test_broken_result_files_are_missing_and_recomputed(toy_work: Path):
    wd = WorkDir(toy_work)
    good = wd.frame_path("toy", 0).read_bytes()
    mutants = list(broken_bytes(good))[:7]
    for i, (_, data) in enumerate(mutants):
        wd.frame_path("toy", i).write_bytes(data)
    before = {p.name: p.read_bytes() for p in (toy_work / "toy").glob("*.npz")}
    code, counts = status_counts(toy_work)
    assert (code, counts) == (12, ["1", "0", "7"])
    res = invoke("toy", toy_work.parent / "frames", "--out", toy_work, "-q", command=TOY)
    assert res.exit_code == 0, res.output
    assert status_counts(toy_work) == (0, ["8", "0", "0"])
    # The good frame was not touched; the broken ones are whole again.
    assert wd.frame_path("toy", 7).read_bytes() == before["000007.npz"]
    for i in range(7):
        assert wd.read_frame("toy", i) is not None


def test_flipped_bytes_are_refused_or_read_whole(toy_work: Path):
    wd = WorkDir(toy_work)
    good = wd.frame_path("toy", 3).read_bytes()
    for what, data in flipped_bytes(good, n=6):
        wd.frame_path("toy", 3).write_bytes(data)
        code, counts = status_counts(toy_work)
        assert code in (0, 12), what
        rec = wd.read_frame("toy", 3)  # None, or a record that loads
        assert rec is None or "fingerprint" in rec or code == 12


def test_foreign_npz_and_bad_fields(toy_work: Path):
    wd = WorkDir(toy_work)
    rec = wd.read_frame("toy", 1)
    path = wd.frame_path("toy", 1)
    cases = [{"mean": np.zeros(3)}]  # no schema, no fingerprint: someone else's npz
    for name in ("schema_version", "fingerprint", "upstream"):
        for _, value in array_mutants(np.asarray(rec.get(name, "x"))):
            cases.append({**rec, name: value})
    for case in cases:
        write_npz_plain(path, case)
        code, counts = status_counts(toy_work)
        assert counts[0] in ("7", "8"), case.keys()
    # A pickled object array is never loaded.
    with open(path, "wb") as fh:
        np.save(fh, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    assert status_counts(toy_work) == (12, ["7", "0", "1"])


def test_broken_failure_records(toy_work: Path):
    wd = WorkDir(toy_work)
    wd.frame_path("toy", 2).unlink()
    for data in (b"", b"{", b"[]", json.dumps({"error": 5}).encode(), b"\xff\xfe"):
        wd.failed_path("toy", 2).write_bytes(data)
        assert status_counts(toy_work) == (0, ["7", "1", "0"])


def test_detect_records_broken_field_by_field_fail_only_their_frame(fit_work: Path):
    """One fit run over frames whose detect records are each broken another way."""
    wd = WorkDir(fit_work)
    good = {i: wd.frame_path("detect", i).read_bytes() for i in range(6)}
    rec = wd.read_frame("detect", 1)
    bad = {
        1: {**rec, "body_xy": np.asarray("not numbers")},
        2: {**rec, "body_conf": np.full(7, 0.9, np.float32)},
        3: {**rec, "feet_xy": np.zeros((2, 2), np.float32), "body_dir": np.full((17, 3), np.inf)},
    }
    for i, r in bad.items():
        write_npz_plain(wd.frame_path("detect", i), r)
    wd.frame_path("detect", 4).write_bytes(good[4][: len(good[4]) // 3])  # cut short
    res = invoke("fit", fit_work, "-q", "--force")
    assert_no_traceback(res)
    assert res.exit_code == 0, res.output
    assert set(wd.frame_indices("fit")) >= {0, 5}
    assert set(wd.failed_indices("fit")) >= {1, 2, 4}
    assert not set(wd.frame_indices("fit")) & set(wd.failed_indices("fit"))
    for i in (0, 5):  # good inputs untouched
        assert wd.frame_path("detect", i).read_bytes() == good[i]


def test_detect_records_with_extreme_numbers(fit_work: Path):
    """Finite but absurd values: fit goes on (frames fail or fit), and never crashes."""
    wd = WorkDir(fit_work)
    rec = wd.read_frame("detect", 1)
    extreme = {
        1: {"body_xy": np.full((18, 2), 1e15, np.float32)},
        2: {"body_dir": np.full((17, 3), 1e30, np.float32)},
        3: {"body_conf": np.full(18, np.inf, np.float32), "face_xy": np.full((30, 2), -1e12)},
        4: {"body_xy": rec["body_xy"] + np.float32(1e7)},
    }
    for i, change in extreme.items():
        write_npz_plain(wd.frame_path("detect", i), {**wd.read_frame("detect", i), **change})
    res = invoke("fit", fit_work, "-q", "--force")
    assert_no_traceback(res)
    assert res.exit_code == 0, res.output
    assert {0, 5} <= set(wd.frame_indices("fit"))
    shape = np.load(fit_work / "fit" / "shape.npz")["phi"]
    assert np.all(np.abs(shape) <= 50)


def test_every_detect_record_broken_is_exit_13(fit_work: Path):
    wd = WorkDir(fit_work)
    for i in range(6):
        wd.frame_path("detect", i).write_bytes(b"garbage")
    res = invoke("fit", fit_work, "-q", "--force")
    assert_clean_failure(res, 13, "none of the 6 frames")


def test_fit_records_broken_for_export(fit_work: Path, tmp_path: Path):
    wd = WorkDir(fit_work)
    rec = wd.read_frame("fit", 2)
    write_npz_plain(wd.frame_path("fit", 2), {**rec, "theta": np.zeros((3, 3), np.float32)})
    wd.frame_path("fit", 3).write_bytes(b"PK\x03\x04 truncated zip")
    write_npz_plain(wd.frame_path("fit", 4), {**rec, "t": np.asarray("x")})
    before = snapshot(fit_work)
    for ext in ("json", "bvh", "glb"):
        res = invoke("export", fit_work, "--to", tmp_path / f"out.{ext}", "-q")
        assert_no_traceback(res)
        assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "out.json").read_text())
    assert data and snapshot(fit_work) == before
    for i in range(6):
        write_npz_plain(wd.frame_path("fit", i), {**rec, "theta": np.zeros((2, 3), np.float32)})
    # Consistent but not of this body model: the model check says so.
    assert_clean_failure(invoke("export", fit_work, "--to", tmp_path / "x.json", "-q"), 2, "model")
