"""--shape files, --intrinsics files and --focal values: refused cleanly before any frame."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from .conftest import TOY
from .fuzzlib import (
    BAD_VALUES,
    assert_clean_failure,
    broken_bytes,
    invoke,
    json_mutants,
    snapshot,
    write_npz_plain,
)


def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


PHI_CASES = [
    ("1e30", np.full(30, 1e30)),
    ("NaN", np.full(30, np.nan)),
    ("inf", np.r_[np.zeros(29), np.inf]),
    ("too few", np.zeros(5)),
    ("2-D", np.zeros((30, 2))),
    ("strings", np.asarray(["a"] * 30)),
    ("empty", np.zeros(0)),
]


def test_shape_files(fit_work: Path, tmp_path: Path):
    from monocap.errors import BadModelFile
    from monocap.fit.stage import read_shape

    shape = tmp_path / "shape.npz"
    good = _npz_bytes(phi=np.zeros(30, np.float32))
    cases = [(what, data) for what, data in broken_bytes(good)]
    cases += [(what, _npz_bytes(phi=phi)) for what, phi in PHI_CASES]
    cases += [("no phi", _npz_bytes(beta=np.zeros(30)))]
    for _what, data in cases:  # the reader, case by case
        shape.write_bytes(data)
        with pytest.raises(BadModelFile):
            read_shape(shape, 30)
    before = snapshot(fit_work)
    for what, data in cases[::5]:  # and the command, for a few
        shape.write_bytes(data)
        res = invoke("fit", fit_work, "-q", "--shape", shape)
        assert_clean_failure(res, 10, "shape"), what
    assert snapshot(fit_work) == before  # no frame, no shape.npz written
    assert_clean_failure(invoke("fit", fit_work, "-q", "--shape", tmp_path / "none.npz"), 3)


def test_the_work_directorys_own_shape_file(fit_work: Path):
    own = fit_work / "fit" / "shape.npz"
    frames = snapshot(fit_work / "fit")
    for what, phi in PHI_CASES[:2]:
        write_npz_plain(own, {"phi": phi})
        assert_clean_failure(invoke("fit", fit_work, "-q"), 10, "shape"), what
    assert snapshot(fit_work / "fit", skip=("shape.npz",)) == frames


@pytest.fixture
def frames_dir(toy_work: Path) -> Path:
    return toy_work.parent / "frames"


def test_intrinsics_files(frames_dir: Path, tmp_path: Path):
    good = {"fx": 100.0, "fy": 100.0, "cx": 31.5, "cy": 23.5}
    path = tmp_path / "K.json"
    cases = [(w, json.dumps(b).encode()) for w, b in json_mutants(good, per_leaf=len(BAD_VALUES))]
    cases += list(broken_bytes(json.dumps(good).encode()))
    cases += [
        ("K 2x2", b'{"K": [[1, 0], [0, 1]]}'),
        ("NaN", b'{"fx": NaN, "fy": 1, "cx": 0, "cy": 0}'),
    ]
    accepted = []
    for k, (what, data) in enumerate(cases):
        path.write_bytes(data)
        out = tmp_path / f"w{k}"
        res = invoke("toy", frames_dir, "--out", out, "-q", "--intrinsics", path, command=TOY)
        if res.exit_code == 0:
            cam = json.loads((out / "meta.json").read_text())["camera"]
            assert all(np.isfinite([cam[k] for k in ("fx", "fy", "cx", "cy")])), what
            assert cam["fx"] > 0 and cam["fy"] > 0, what
            accepted.append(what)
            continue
        assert_clean_failure(res, 2, "intrinsics"), what
        assert not out.exists(), what
    # Only a principal point at 0 or -1 (a strange camera, not a broken file) may pass.
    assert all(w.startswith(("cx", "cy")) for w in accepted), accepted
    res = invoke(
        "toy",
        frames_dir,
        "--out",
        tmp_path / "w2",
        "--intrinsics",
        tmp_path / "no.json",
        command=TOY,
    )
    assert_clean_failure(res, 3)


@pytest.mark.parametrize("focal", ["inf", "nan", "-5", "0", "1e300", "-inf"])
def test_focal_values(frames_dir: Path, tmp_path: Path, focal: str):
    res = invoke("toy", frames_dir, "--out", tmp_path / "w", "-q", "--focal", focal, command=TOY)
    assert_clean_failure(res, 2, "--focal")
    assert not (tmp_path / "w").exists()
