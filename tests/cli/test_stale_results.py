"""A result on disk is current and complete, or absent: failed recomputes, status, export."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import cv2
import numpy as np
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.cli.status import stage_status
from monocap.io.workdir import Freshness, WorkDir
from monocap.stage import StageContext, run_stage

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import toy_stage

runner = CliRunner()
toy = toy_stage.make_app()


class Doubler:
    """A later stage: reads toy's result of the same frame (like fit reads detect)."""

    name = "double"
    version = 1
    needs_frames = False

    def settings(self) -> dict:
        return {}

    def input_fingerprint(self, ctx, index: int) -> str:
        rec = ctx.load("toy", index, ("fingerprint",))
        return "missing" if rec is None else str(rec["fingerprint"])

    def process(self, ctx, index, image, previous):
        rec = ctx.load("toy", index)
        if rec is None:
            from monocap.errors import FrameError

            raise FrameError("no toy result")
        return {"double": 2 * rec["mean"]}


def toy_run(src: Path, work: Path, *extra: str):
    return runner.invoke(toy, ["toy", str(src), "--out", str(work), "--quiet", *extra])


def status_line(work: Path, stage: str):
    res = runner.invoke(app, ["status", str(work)])
    line = next(ln for ln in res.output.splitlines() if ln.startswith(stage))
    return res.exit_code, line.split()[1:]


def test_failed_recompute_removes_the_old_result(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert toy_run(image_dir, work).exit_code == 0
    assert WorkDir(work).frame_path("toy", 2).is_file()
    # Frame 2 changes into one the stage rejects: its old result must not survive.
    cv2.imwrite(str(image_dir / "f3.png"), np.zeros((48, 64, 3), np.uint8))
    assert toy_run(image_dir, work, "--force").exit_code == 0
    wd = WorkDir(work)
    assert not wd.frame_path("toy", 2).exists()
    assert wd.failed_path("toy", 2).is_file()
    assert status_line(work, "toy") == (0, ["11", "1", "0"])


def test_later_stage_and_status_see_a_changed_input(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert toy_run(image_dir, work).exit_code == 0
    wd = WorkDir(work)
    ctx = StageContext(work=wd, meta=wd.read_meta())
    rep = run_stage(Doubler(), ctx, ctx.meta.selected(), progress=False)
    assert rep.computed == 12
    assert stage_status(wd, "double", ctx.meta.selected()).done == 12
    # toy's frame 4 is recomputed from another image; double's frame 4 is now out of date.
    cv2.imwrite(str(image_dir / "f5.png"), np.full((48, 64, 3), 99, np.uint8))
    assert toy_run(image_dir, work, "--force").exit_code == 0
    st = stage_status(wd, "double", ctx.meta.selected())
    assert (st.done, st.missing, st.stale) == (11, 1, 1)
    # Export and the other readers skip it as a gap, not serve it.
    assert not Freshness(wd).current("double", 4)
    assert wd.read_current("double", 4, ("double",)) is None
    assert wd.read_current("double", 3, ("double",)) is not None
    # Frame 4 of toy fails now: double's recompute fails and removes its stale result too.
    cv2.imwrite(str(image_dir / "f5.png"), np.zeros((48, 64, 3), np.uint8))
    assert toy_run(image_dir, work, "--force").exit_code == 0
    rep = run_stage(Doubler(), ctx, ctx.meta.selected(), progress=False)
    assert list(rep.failed) == [4] and not wd.frame_path("double", 4).exists()


def test_status_checks_the_files_not_their_names(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert toy_run(image_dir, work, "--end", "6").exit_code == 0
    assert status_line(work, "toy") == (0, ["6", "0", "0"])
    wd = WorkDir(work)
    wd.frame_path("toy", 0).write_bytes(b"garbage, not a zip")
    blob = wd.frame_path("toy", 1).read_bytes()
    wd.frame_path("toy", 1).write_bytes(blob[: len(blob) // 2])
    # Same file, another schema version: out of date as well.
    data = wd.read_frame("toy", 2)
    wd.write_frame("toy", 2, {**data, "schema_version": np.int64(0)})
    code, counts = status_line(work, "toy")
    assert (code, counts) == (12, ["3", "0", "3"])
    res = runner.invoke(app, ["status", str(work)])
    assert "Traceback" not in res.output and "out of date" in res.output
    # The source itself changed (another image of another size at frame 3): no result is
    # known to be of this source any more.
    cv2.imwrite(str(image_dir / "f4.png"), np.full((48, 64, 3), 7, np.uint8))
    assert status_line(work, "toy") == (12, ["0", "0", "6"])
    assert toy_run(image_dir, work, "--end", "6", "--force").exit_code == 0
    assert status_line(work, "toy") == (0, ["6", "0", "0"])


def test_status_ignores_folders_that_are_no_stage(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert toy_run(image_dir, work).exit_code == 0
    (work / "plots").mkdir()
    (work / "plots" / "x.png").write_bytes(b"png")
    res = runner.invoke(app, ["status", str(work)])
    assert res.exit_code == 0 and "plots" not in res.output


class Tripler(Doubler):
    """A third stage: reads double's result (like refine reads fit)."""

    name = "triple"

    def input_fingerprint(self, ctx, index: int) -> str:
        rec = ctx.load("double", index, ("fingerprint",))
        return "missing" if rec is None else str(rec["fingerprint"])

    def process(self, ctx, index, image, previous):
        rec = ctx.load("double", index)
        if rec is None:
            from monocap.errors import FrameError

            raise FrameError("no current double result")
        return {"triple": 1.5 * rec["double"]}


def test_a_later_stage_does_not_build_on_an_out_of_date_result(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert toy_run(image_dir, work).exit_code == 0
    wd = WorkDir(work)
    ctx = StageContext(work=wd, meta=wd.read_meta())
    assert run_stage(Doubler(), ctx, ctx.meta.selected(), progress=False).computed == 12
    # toy's frame 4 changes; double is not rerun, so its frame 4 is out of date ...
    cv2.imwrite(str(image_dir / "f5.png"), np.full((48, 64, 3), 99, np.uint8))
    assert toy_run(image_dir, work, "--force").exit_code == 0
    ctx = StageContext(work=wd, meta=wd.read_meta())
    rep = run_stage(Tripler(), ctx, ctx.meta.selected(), progress=False)
    # ... and triple refuses to use it, rather than pass the old capture on.
    assert list(rep.failed) == [4] and rep.computed == 11


def _age(folder: Path, seconds: float = 60.0) -> None:
    """Date every file in ``folder`` ``seconds`` back, so Freshness keeps their heads."""
    for f in folder.glob("*.npz"):
        st = f.stat()
        os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns - int(seconds * 1e9)))


def test_remembered_answers_follow_a_rewritten_input(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    assert toy_run(image_dir, work).exit_code == 0
    wd = WorkDir(work)
    ctx = StageContext(work=wd, meta=wd.read_meta())
    run_stage(Doubler(), ctx, ctx.meta.selected(), progress=False)
    _age(wd.stage_dir("toy"))
    _age(wd.stage_dir("double"))
    assert all(Freshness(wd).current("double", i) for i in range(12))  # heads now kept
    # toy's frame 4 rewritten (atomically: a new file) from another image: double's frame 4
    # is out of date at once, even to a checker whose answers were kept before.
    cv2.imwrite(str(image_dir / "f5.png"), np.full((48, 64, 3), 99, np.uint8))
    assert toy_run(image_dir, work, "--force").exit_code == 0
    _age(wd.stage_dir("toy"))
    assert not Freshness(wd).current("double", 4)
    assert Freshness(wd).current("double", 3)
    assert ctx.load("double", 4) is None and ctx.load("double", 3) is not None
