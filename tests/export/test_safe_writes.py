"""Writers (export, render, report, synth) never destroy what they must not, or leave a mix."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.io.workdir import WorkDir

runner = CliRunner()


def invoke(*args):
    res = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in res.output
    return res


@pytest.mark.parametrize("name", ["meta.json", "fit", "fit/000000.npz", "eval.json", "."])
def test_export_refuses_the_work_directorys_own_files(work: WorkDir, name: str):
    before = work.meta_path.read_bytes()
    frame = work.frame_path("fit", 0).read_bytes()
    target = work.root / name if name != "." else work.root.with_suffix(".obj")
    if name == "fit":
        target = work.root / "fit.ply"  # a mesh folder WORK/fit/
    res = invoke("export", work.root, "--to", target, "-q")
    assert res.exit_code == 2, res.output
    assert "refusing to overwrite" in res.output
    assert work.meta_path.read_bytes() == before
    assert work.frame_path("fit", 0).read_bytes() == frame


def test_report_and_render_refuse_the_work_directorys_files(work: WorkDir):
    before = work.meta_path.read_bytes()
    res = invoke("report", work.root, "--to", work.meta_path)
    assert res.exit_code == 2 and "refusing" in res.output
    res = invoke("render", work.root, "--to", work.root / "fit.png")
    assert res.exit_code == 2 and "refusing" in res.output
    source = sorted((work.root.parent / "frames").iterdir())[0]
    res = invoke("export", work.root, "--to", source.with_suffix(".json"), "-q")
    assert res.exit_code == 0  # a new file beside the source is fine
    # PNG frames into the source folder itself would replace the source.
    res = invoke("render", work.root, "--to", work.root.parent / "frames")
    assert res.exit_code == 2 and "the source" in res.output
    assert len(list((work.root.parent / "frames").glob("img*.png"))) == 6
    assert work.meta_path.read_bytes() == before


def test_mesh_reexport_leaves_no_older_frames(work: WorkDir, tmp_path: Path):
    out = tmp_path / "meshes.ply"
    assert invoke("export", work.root, "--to", out, "-q").exit_code == 0
    assert len(list((tmp_path / "meshes").glob("*.ply"))) == 6
    assert invoke("export", work.root, "--to", out, "--frames", "2:4", "-q").exit_code == 0
    assert sorted(p.name for p in (tmp_path / "meshes").iterdir()) == ["000002.ply", "000003.ply"]
    # A folder holding someone else's files is never replaced.
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    res = invoke("export", work.root, "--to", tmp_path / "mine.obj", "-q")
    assert res.exit_code == 2 and "holds other files" in res.output
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


class _DroppingWriter:
    """A VideoWriter that opens but writes nothing, as OpenCV's does on a full disk."""

    def __init__(self, path, *args):
        self.path = path
        Path(path).write_bytes(b"")

    def isOpened(self):
        return True

    def write(self, image):
        pass

    def release(self):
        pass


def test_render_checks_the_video_writer(work: WorkDir, tmp_path: Path, monkeypatch):
    out = tmp_path / "overlay.avi"
    assert invoke("render", work.root, "--to", out).exit_code == 0
    before = out.read_bytes()
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    cap.release()
    monkeypatch.setattr(cv2, "VideoWriter", _DroppingWriter)
    res = invoke("render", work.root, "--to", out, "-q")
    assert res.exit_code != 0 and res.output.count("\n") == 1, res.output
    assert "video writer failed" in res.output or "no space" in res.output
    assert out.read_bytes() == before  # the earlier overlay is untouched
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_png_render_replaces_the_whole_folder(work: WorkDir, tmp_path: Path):
    out = tmp_path / "frames_out"
    assert invoke("render", work.root, "--to", out).exit_code == 0
    (out / "000099.png").write_bytes(cv2.imencode(".png", np.zeros((2, 2, 3), np.uint8))[1])
    assert invoke("render", work.root, "--to", out).exit_code == 0
    assert sorted(p.name for p in out.iterdir()) == [f"{i:06d}.png" for i in range(6)]


def test_synth_force_with_fewer_frames_keeps_no_old_ones(tmp_path: Path):
    out = tmp_path / "seq"
    args = ("synth", out, "--size", "96x64", "--noise", "0")
    assert invoke(*args, "--frames", "4").exit_code == 0
    assert invoke(*args, "--frames", "2").exit_code == 2  # no --force: refused
    assert invoke(*args, "--frames", "2", "--force").exit_code == 0
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["000000.png", "000001.png"]
    assert sorted(p.name for p in out.iterdir()) == ["camera.json", "frames", "gt.npz"]
    # Someone's own file among the frames: synth refuses rather than delete it.
    (out / "frames" / "notes.txt").write_text("mine")
    res = invoke(*args, "--frames", "2", "--force")
    assert res.exit_code == 2 and "did not write" in res.output
    assert (out / "frames" / "notes.txt").exists() and (out / "gt.npz").exists()
