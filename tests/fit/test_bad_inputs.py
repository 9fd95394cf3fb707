"""fit never ends in a traceback on one bad frame, a bad camera or a bad shape."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.cli.app import app
from synthetic_work import make_work

runner = CliRunner()


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fitbad")
    work, *_ = make_work(root, n=5, size=(320, 240), focal=300.0)
    return work.root


def fresh(base: Path, tmp_path: Path):
    from shutil import copytree

    from monocap.io.workdir import WorkDir

    # The source frames are found by meta.json's absolute path, so only WORK is copied.
    copytree(base, tmp_path / "work", ignore=lambda d, names: ["fit"] if d == str(base) else [])
    return WorkDir(tmp_path / "work")


def fit(work, *args):
    res = runner.invoke(app, ["fit", str(work.root), "-q", *map(str, args)])
    assert "Traceback" not in res.output, res.output
    return res


@pytest.mark.parametrize(
    "field, value",
    [
        ("body_xy", np.zeros((5, 2), np.float32)),  # wrong shape
        ("body_xy", np.asarray("hello")),  # not numbers
        ("body_xy", np.full((18, 2), 1e30, np.float32)),  # absurd pixels
        ("body_dir", np.full((17, 3), np.inf, np.float32)),  # broken POFs
        ("feet_xy", np.zeros((3,), np.float32)),
    ],
)
def test_one_bad_detection_fails_one_frame(base, tmp_path, field, value):
    work = fresh(base, tmp_path)
    rec = work.read_frame("detect", 2)
    work.write_frame("detect", 2, {**rec, field: value})
    res = fit(work)
    assert res.exit_code == 0, res.output
    done = set(work.frame_indices("fit"))
    assert {0, 1, 3, 4} <= done
    if 2 not in done:
        assert work.failed_path("fit", 2).is_file()
    assert (work.root / "fit" / "shape.npz").is_file()


def test_a_camera_that_is_no_camera_is_refused(base, tmp_path):
    work = fresh(base, tmp_path)
    meta = json.loads(work.meta_path.read_text())
    for bad in (float("inf"), -5.0, 0.0, float("nan"), 1e300):
        meta["camera"]["fx"] = bad
        work.meta_path.write_text(json.dumps(meta))
        res = fit(work)
        assert res.exit_code == 6 and "camera" in res.output, res.output
        assert res.output.count("\n") == 1
    assert not work.frame_indices("fit")


@pytest.mark.parametrize(
    "phi, message",
    [
        (np.full(30, 1e30), "out of range"),
        (np.full(30, np.nan), "not finite"),
        (np.zeros(7), "components"),
        (np.asarray("abc"), "not numbers"),
    ],
)
def test_bad_shape_files_are_refused(base, tmp_path, phi, message):
    work = fresh(base, tmp_path)
    shape = tmp_path / "shape.npz"
    np.savez(shape, phi=phi)
    res = fit(work, "--shape", shape)
    assert res.exit_code == 10 and message in res.output, res.output
    assert "coincide" not in res.output
    assert not work.frame_indices("fit")


def test_a_bad_shard_writes_nothing(base, tmp_path):
    work = fresh(base, tmp_path)
    res = fit(work, "--shard", "3/2")
    assert res.exit_code == 2
    assert not (work.root / "fit").exists()
