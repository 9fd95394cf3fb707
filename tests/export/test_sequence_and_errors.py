"""The sequence loader, frame ranges, stage choice, and the export errors a user can cause."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from export_workdata import known_params, make_work
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.errors import (
    NoFrames,
    PermissionDenied,
    StageInputMissing,
    UsageError,
)
from monocap.export.sequence import (
    FrameRange,
    format_ranges,
    load_sequence,
    parse_frame_range,
    pick_stage,
)
from monocap.export.target import export_work
from monocap.io.workdir import WorkDir

runner = CliRunner()


def test_sequence_stacks_present_frames_and_lists_gaps(gappy_work, model) -> None:
    seq = load_sequence(gappy_work, "fit")
    assert list(seq.frames) == [0, 1, 4, 5, 7] and seq.gaps == (2, 3, 6)
    assert seq.failed == {6: "no person"} and seq.gap_text() == "2-3, 6"
    assert seq.theta.shape == (5, model.n_joints, 3) and seq.sigma.shape == (5, model.n_expr)
    assert seq.field("joints").shape == (5, model.n_joints, 3)
    assert seq.names("joint_names") == model.joint_names
    assert np.allclose(seq.params(2).theta, known_params(model, 4).theta, atol=1e-6)
    assert np.allclose(seq.shape(), known_params(model, 0).phi, atol=1e-6)
    assert seq.fps == 25.0


def test_sequence_range_and_unreadable_file(gappy_work) -> None:
    (gappy_work.frame_path("fit", 5)).write_bytes(b"not an npz")
    seq = load_sequence(gappy_work, "fit", FrameRange(1, 6))
    assert list(seq.frames) == [1, 4] and seq.gaps == (2, 3, 5)
    with pytest.raises(NoFrames):
        load_sequence(gappy_work, "fit", FrameRange(2, 4))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (None, FrameRange()),
        ("3:9", FrameRange(3, 9)),
        ("3:", FrameRange(3, None)),
        (":9", FrameRange(None, 9)),
        ("4", FrameRange(4, 5)),
    ],
)
def test_parse_frame_range(text, expected) -> None:
    assert parse_frame_range(text) == expected


@pytest.mark.parametrize("text", ["a:b", "5:5", "9:3", "-1:4", "1:2:3"])
def test_parse_frame_range_rejects(text) -> None:
    with pytest.raises(UsageError):
        parse_frame_range(text)


def test_format_ranges() -> None:
    assert format_ranges([1, 2, 3, 7, 9, 10]) == "1-3, 7, 9-10" and format_ranges([]) == ""


def test_pick_stage_prefers_refine_and_names_missing(tmp_path: Path, model) -> None:
    work = make_work(tmp_path / "a", n_frames=3)
    assert pick_stage(work, None) == "fit"
    with pytest.raises(StageInputMissing, match="no refine results .*fit.*--stage fit"):
        pick_stage(work, "refine")
    make_work(tmp_path / "a", n_frames=3, stage="refine", present=[0, 1])
    assert pick_stage(work, None) == "refine"
    bare = make_work(tmp_path / "b", n_frames=3, present=[])
    with pytest.raises(StageInputMissing, match="neither refine nor fit"):
        pick_stage(bare, None)


def test_not_a_work_dir(tmp_path: Path, model) -> None:
    with pytest.raises(StageInputMissing, match="not a monocap work directory"):
        export_work(tmp_path, tmp_path / "x.bvh", model)


def test_unknown_extension_and_directory_target(work, model, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="unknown format"):
        export_work(work.root, tmp_path / "x.abc", model)
    (tmp_path / "dir.glb").mkdir()
    with pytest.raises(UsageError, match="is a directory"):
        export_work(work.root, tmp_path / "dir.glb", model)


def test_target_under_a_file_is_unwritable(work, model, tmp_path: Path) -> None:
    (tmp_path / "plain.txt").write_text("x")
    with pytest.raises(PermissionDenied, match="cannot write .*not a writable folder"):
        export_work(work.root, tmp_path / "plain.txt" / "x.bvh", model)
    res = runner.invoke(
        app, ["export", str(work.root), "--to", str(tmp_path / "plain.txt" / "x.glb")]
    )
    assert res.exit_code == PermissionDenied.exit_code and "cannot write" in res.stderr


def test_unwritable_target(work, model, tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        with pytest.raises(PermissionDenied, match="cannot write"):
            export_work(work.root, locked / "x.glb", model)
    finally:
        locked.chmod(0o700)


def test_model_mismatch_is_a_usage_error(tmp_path: Path, model) -> None:
    work = make_work(tmp_path, n_frames=2)
    path = work.frame_path("fit", 0)
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data["joint_names"] = np.asarray(["a", "b"])
    work.write_frame("fit", 0, data)
    with pytest.raises(UsageError, match="body model"):
        export_work(work.root, tmp_path / "x.bvh", model, frames=FrameRange(0, 1))


def test_cli_export_summary_lists_gaps(gappy_work, tmp_path: Path) -> None:
    out = tmp_path / "c.bvh"
    res = runner.invoke(app, ["export", str(gappy_work.root), "--to", str(out)])
    assert res.exit_code == 0, res.output
    assert "5 frames (0-7) of fit" in res.stderr and "gaps: 2-3, 6 (1 failed)" in res.stderr
    assert out.is_file()


def test_cli_export_frames_and_stage(gappy_work, tmp_path: Path) -> None:
    out = tmp_path / "c.json"
    res = runner.invoke(
        app,
        [
            "export",
            str(gappy_work.root),
            "--to",
            str(out),
            "--frames",
            "4:8",
            "--stage",
            "fit",
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    assert res.stderr == ""
    assert '"frame":4' in out.read_text() and '"frame":1,' not in out.read_text()


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["--to", "x.abc"], UsageError.exit_code, "unknown format"),
        (["--to", "x.bvh", "--stage", "refine"], StageInputMissing.exit_code, "no refine results"),
        (["--to", "x.bvh", "--frames", "9:3"], UsageError.exit_code, "range is empty"),
        (["--to", "x.bvh", "--frames", "100:200"], NoFrames.exit_code, "no readable results"),
        (["--to", "x.bvh", "--fps", "-2"], UsageError.exit_code, "--fps"),
    ],
)
def test_cli_export_errors(work: WorkDir, tmp_path: Path, args, code, message) -> None:
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    res = runner.invoke(app, ["export", str(work.root), *args])
    assert res.exit_code == code, res.output
    assert message in res.stderr and res.stderr.startswith("monocap: error:")
    assert "Traceback" not in res.output


def test_per_frame_strings_are_stacked_and_names_kept_once(tmp_path: Path, model) -> None:
    work = make_work(tmp_path, n_frames=3)
    for i, status in enumerate(["tracked", "fallback", "tracked"]):
        with np.load(work.frame_path("fit", i), allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        data["refine_status"] = np.asarray(status)
        if i == 1:
            data["chain_b_theta"] = np.zeros((model.n_joints, 3))
        work.write_frame("fit", i, data)
    seq = load_sequence(work, "fit")
    assert list(seq.field("refine_status")) == ["tracked", "fallback", "tracked"]
    assert seq.names("projection") == ("perspective",) and "refine_status" not in seq.constants
    assert seq.field("chain_b_theta") is None  # only in some frames
