"""The stage driver and the shared stage options, exercised through a test-only stage."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.io.workdir import SCHEMA_VERSION, WorkDir

TOY = Path(__file__).resolve().parents[1] / "toy_stage.py"
sys.path.insert(0, str(TOY.parent))
import toy_stage  # noqa: E402

runner = CliRunner()
app = toy_stage.make_app()


def run(*args: str):
    return runner.invoke(app, ["toy", *map(str, args), "--quiet"])


def files(stage_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(stage_dir.iterdir())}


def test_run_writes_meta_and_frames(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    res = run(image_dir, "--out", work)
    assert res.exit_code == 0, res.output
    meta = json.loads((work / "meta.json").read_text())
    assert meta["source"]["frame_count"] == 12
    assert meta["source"]["image_size"] == [64, 48]
    assert meta["camera"]["fx"] == pytest.approx(80.0)  # hypot(64, 48)
    assert meta["camera"]["cx"] == 31.5  # pixel centres at integers: (W - 1) / 2
    assert meta["versions"]["monocap"]
    assert sorted(p.name for p in (work / "toy").glob("*.npz"))[:2] == ["000000.npz", "000001.npz"]
    data = WorkDir(work).read_frame("toy", 3)
    assert int(data["schema_version"]) == SCHEMA_VERSION == 2 and int(data["frame_index"]) == 3
    assert str(data["frame_name"]) == "f4.png" and np.isnan(float(data["frame_time"]))
    assert bool(data["warm"]) is True
    assert bool(WorkDir(work).read_frame("toy", 0)["warm"]) is False


def test_camera_options(image_dir: Path, tmp_path: Path):
    assert run(image_dir, "--out", tmp_path / "a", "--focal", "500").exit_code == 0
    cam = json.loads((tmp_path / "a" / "meta.json").read_text())["camera"]
    assert (cam["fx"], cam["fy"], cam["cx"]) == (500.0, 500.0, 31.5)
    k = tmp_path / "K.json"
    k.write_text(json.dumps({"fx": 400, "fy": 410, "cx": 30, "cy": 20}))
    assert run(image_dir, "--out", tmp_path / "b", "--intrinsics", k).exit_code == 0
    cam = json.loads((tmp_path / "b" / "meta.json").read_text())["camera"]
    assert (cam["fx"], cam["fy"], cam["cx"], cam["cy"]) == (400.0, 410.0, 30.0, 20.0)
    k.write_text("{not json")
    res = run(image_dir, "--out", tmp_path / "c", "--intrinsics", k)
    assert res.exit_code == 2 and "intrinsics" in res.output
    assert run(image_dir, "--out", tmp_path / "d", "--focal", "-3").exit_code == 2


def test_resume_skips_done_and_redoes_stale(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert run(image_dir, "--out", work).exit_code == 0
    before = files(work / "toy")
    res = runner.invoke(app, ["toy", str(image_dir), "--out", str(work)])
    assert "0 computed, 12 already done" in res.output
    assert files(work / "toy") == before
    # A corrupt file and a stale one are redone, the others kept.
    (work / "toy" / "000004.npz").write_bytes(b"garbage")
    res = runner.invoke(app, ["toy", str(image_dir), "--out", str(work)])
    assert "1 computed, 11 already done" in res.output
    assert files(work / "toy") == before
    res = runner.invoke(app, ["toy", str(image_dir), "--out", str(work), "--gain", "2"])
    assert "12 computed" in res.output
    res = runner.invoke(app, ["toy", str(image_dir), "--out", str(work), "--gain", "2", "--force"])
    assert "12 computed, 0 already done" in res.output


def test_frame_selection(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert run(image_dir, "--out", work, "--start", "2", "--end", "9", "--step", "3").exit_code == 0
    assert WorkDir(work).frame_indices("toy") == [2, 5, 8]
    assert run(image_dir, "--out", work, "--start", "50").exit_code == 4


def test_errors_have_codes_and_one_line(image_dir: Path, tmp_path: Path):
    res = run(tmp_path / "missing", "--out", tmp_path / "w")
    assert res.exit_code == 3
    assert res.output.strip().startswith("monocap: error:") and "Traceback" not in res.output
    (tmp_path / "empty").mkdir()
    assert run(tmp_path / "empty", "--out", tmp_path / "w").exit_code == 4
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"nope" * 50)
    assert run(bad, "--out", tmp_path / "w").exit_code == 5
    # A work dir made from another source is refused unless --force.
    assert run(image_dir, "--out", tmp_path / "w2").exit_code == 0
    other = tmp_path / "other"
    other.mkdir()
    cv2.imwrite(str(other / "a.png"), np.zeros((8, 8, 3), np.uint8))
    res = run(other, "--out", tmp_path / "w2")
    assert res.exit_code == 6 and "--force" in res.output
    assert run(other, "--out", tmp_path / "w2", "--force").exit_code == 0
    assert run(image_dir, "--out", tmp_path / "w3", "--shard", "4/3").exit_code == 2


@pytest.mark.parametrize(("code", "exit_code"), [(errno.EACCES, 7), (errno.ENOSPC, 8)])
def test_permission_and_disk_full(image_dir, tmp_path, monkeypatch, code, exit_code):
    import monocap.io.workdir as wd

    def refuse(path, arrays, compress=True):
        raise OSError(code, os.strerror(code), str(path))

    monkeypatch.setattr(wd, "write_npz", refuse)
    res = run(image_dir, "--out", tmp_path / "w")
    assert res.exit_code == exit_code, res.output
    assert "Traceback" not in res.output and len(res.output.strip().splitlines()) == 1


def test_bad_frame_is_recorded_and_others_kept(image_dir: Path, tmp_path: Path):
    (image_dir / "f3.png").write_bytes(b"corrupt")
    cv2.imwrite(str(image_dir / "f7.png"), np.zeros((48, 64, 3), np.uint8))  # toy fails on black
    work = tmp_path / "work"
    res = runner.invoke(app, ["toy", str(image_dir), "--out", str(work)])
    assert res.exit_code == 0
    assert "2 failed" in res.output
    w = WorkDir(work)
    assert w.failed_indices("toy") == [2, 6]
    assert len(w.frame_indices("toy")) == 10
    meta = json.loads((work / "meta.json").read_text())
    assert set(meta["failures"]["toy"]) == {"000002", "000006"}
    assert "frame is black" in meta["failures"]["toy"]["000006"]
    # The frame after a failure starts cold.
    assert bool(w.read_frame("toy", 3)["warm"]) is False


def _spawn(*args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(TOY), "toy", *map(str, args), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def test_killed_run_resumes_to_identical_files(video: Path, tmp_path: Path, kill_when_written):
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    assert _spawn(video, "--out", clean).wait(timeout=120) == 0
    proc = _spawn(video, "--out", killed, "--sleep", "0.1")
    assert 5 <= kill_when_written(proc, killed / "toy", "*.npz", 5) < 20
    assert _spawn(video, "--out", killed).wait(timeout=120) == 0
    assert files(killed / "toy") == files(clean / "toy")
    rec = WorkDir(clean).read_frame("toy", 10)
    assert float(rec["frame_time"]) == pytest.approx(10 / 25.0)
    assert str(rec["frame_name"]) == "clip.avi#10"
    assert not list((killed / "toy").glob(".*"))  # no temporary files left behind


def test_shards_fill_one_work_dir(video: Path, tmp_path: Path):
    work = tmp_path / "work"
    procs = [_spawn(video, "--out", work, "--shard", f"{k}/3") for k in (1, 2, 3)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0, 0]
    w = WorkDir(work)
    assert w.frame_indices("toy") == list(range(20))
    cold = [i for i in range(20) if not bool(w.read_frame("toy", i)["warm"])]
    assert cold == [0, 6, 13]  # contiguous blocks, each starting cold


def test_a_bug_stops_the_run_and_its_threads_and_keeps_the_finished_records(
    image_dir: Path, tmp_path: Path
):
    import threading

    from monocap.pipeline.context import context_for_source
    from monocap.stage import run_stage

    class Buggy(toy_stage.ToyStage):
        def process(self, ctx, index, image, previous):
            if index == 5:
                raise RuntimeError("a bug")
            return super().process(ctx, index, image, previous)

    ctx = context_for_source(str(image_dir), tmp_path / "work")
    with pytest.raises(RuntimeError, match="a bug"):
        run_stage(Buggy(), ctx, ctx.meta.selected(), progress=False)
    assert not [t for t in threading.enumerate() if t.name.startswith(("prefetch", "writer"))]
    # The frames before the bug were written (the writer finished them), none after it.
    assert WorkDir(tmp_path / "work").frame_indices("toy") == [0, 1, 2, 3, 4]
