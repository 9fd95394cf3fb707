"""meta.json is checked field by field: a malformed one is exit 6 with one line, no traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from monocap.camera import focal_intrinsics, load_intrinsics
from monocap.cli.app import app
from monocap.errors import UsageError
from monocap.io.sources import open_source
from monocap.io.workdir import WorkDir

runner = CliRunner()


@pytest.fixture
def work(image_dir: Path, tmp_path: Path) -> WorkDir:
    w = WorkDir(tmp_path / "work")
    w.init(
        open_source(image_dir).info,
        focal_intrinsics(80, 64, 48),
        {"start": 0, "end": None, "step": 1},
    )
    return w


BAD = [
    ("source.frame_count", 10**10),
    ("source.frame_count", "12"),
    ("source.frame_count", 0),
    ("source.frame_count", True),
    ("source.fps", "fast"),
    ("source.fps", -1),
    ("source.image_size", [64]),
    ("source.image_size", [64, -48]),
    ("source.image_size", "64x48"),
    ("source.kind", "dvd"),
    ("source.path", 7),
    ("frames.step", 0),
    ("frames.start", -1),
    ("frames.end", "x"),
    ("camera.fx", "wide"),
    ("camera.fy", None),
    ("camera.cx", 1e300),
    ("versions", []),
    ("failures", {"fit": 3}),
    ("source", None),
    ("schema_version", "one"),
]


@pytest.mark.parametrize("where, value", BAD)
def test_malformed_meta_is_one_line_exit_6(work: WorkDir, where: str, value):
    meta = json.loads(work.meta_path.read_text())
    node = meta
    *path, last = where.split(".")
    for key in path:
        node = node[key]
    node[last] = value
    work.meta_path.write_text(json.dumps(meta))
    res = runner.invoke(app, ["status", str(work.root)])
    assert res.exit_code == 6, res.output
    assert res.output.count("\n") == 1 and "corrupt" in res.output


@pytest.mark.parametrize("blob", [b"", b"\xff\xfe\x00binary", b"[" * 100000, b"[1, 2]", b"null"])
def test_meta_that_is_no_json_object(work: WorkDir, blob: bytes):
    work.meta_path.write_bytes(blob)
    res = runner.invoke(app, ["status", str(work.root)])
    assert res.exit_code == 6 and res.output.count("\n") == 1, res.output


@pytest.mark.parametrize("focal", [float("inf"), float("nan"), -1.0, 0.0, 1e12])
def test_focal_must_be_a_camera(focal: float):
    with pytest.raises(UsageError):
        focal_intrinsics(focal, 64, 48)


@pytest.mark.parametrize(
    "text",
    [
        '{"fx": "inf", "fy": 1, "cx": 0, "cy": 0}',
        '{"fx": 1e999, "fy": 1, "cx": 0, "cy": 0}',
        '{"K": [[1, 0], [0, 1]]}',
        "[1, 2, 3]",
        '{"fx": 100, "fy": 100, "cx": NaN, "cy": 0}',
    ],
)
def test_intrinsics_files_are_checked(tmp_path: Path, text: str):
    path = tmp_path / "K.json"
    path.write_text(text)
    with pytest.raises(UsageError):
        load_intrinsics(path)


def test_out_naming_a_file(image_dir: Path, tmp_path: Path):
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import toy_stage

    target = tmp_path / "afile"
    target.write_text("x")
    res = runner.invoke(toy_stage.make_app(), ["toy", str(image_dir), "--out", str(target)])
    assert res.exit_code == 2 and "is a file" in res.output
    assert target.read_text() == "x"


def test_bad_shard_leaves_meta_as_it_was(image_dir: Path, tmp_path: Path):
    work = tmp_path / "w"
    base = ["detect", str(image_dir), "--out", str(work), "--models-dir", str(tmp_path / "none")]
    res = runner.invoke(app, [*base, "--shard", "0/3"])
    assert res.exit_code == 2 and not work.exists(), res.output
