"""docs/cli.md's exit codes are the ones the commands give: the table, and one case each."""

from __future__ import annotations

import errno
import os
import re
import subprocess
from pathlib import Path

import cv2
import pytest

import monocap.errors as errors

from .conftest import TOY
from .fuzzlib import assert_clean_failure, assert_no_traceback, invoke

DOCS = Path(__file__).resolve().parents[2] / "docs" / "cli.md"


def documented_codes() -> dict[int, str]:
    text = DOCS.read_text().split("## Exit codes", 1)[1]
    return {int(m[1]): m[2] for m in re.finditer(r"^\| (\d+) \| (.+) \|$", text, re.M)}


def test_the_table_lists_every_code_of_errors_py():
    classes = [c for c in vars(errors).values() if isinstance(c, type)]
    codes = {c.exit_code for c in classes if issubclass(c, errors.MonocapError)}
    # 0 success, 2 typer's usage errors too, 70 a bug, 130 Ctrl-C: not MonocapErrors.
    assert set(documented_codes()) == codes | {0, 2, 70, 130}


def _broken_writer(code):
    def refuse(*args, **kwargs):
        raise OSError(code, os.strerror(code), "somewhere")

    return refuse


def test_each_documented_code(toy_work: Path, fit_work: Path, tmp_path: Path, monkeypatch):
    frames = toy_work.parent / "frames"
    seen: dict[int, str] = {}

    def expect(code: int, *args, command=None, words=()):
        res = invoke(*args) if command is None else invoke(*args, command=command)
        if code == 0:
            assert_no_traceback(res)
            assert res.exit_code == 0, res.output
        elif code in (70, 130):
            assert res.exit_code == code, res.output
            assert "Traceback" not in res.output
        else:
            assert_clean_failure(res, code, *words)
        seen[code] = " ".join(map(str, args[:1]))

    expect(0, "status", toy_work)
    res = invoke("status", toy_work, "--no-such-option")  # typer's own usage error: also 2
    assert res.exit_code == 2 and "No such option" in res.output
    expect(2, "toy", frames, "--out", tmp_path / "w2", "--shard", "5/2", command=TOY)
    expect(3, "status", tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    expect(4, "toy", tmp_path / "empty", "--out", tmp_path / "w4", command=TOY)
    (tmp_path / "bad.avi").write_bytes(b"not a video" * 100)
    expect(5, "toy", tmp_path / "bad.avi", "--out", tmp_path / "w5", command=TOY)
    other = tmp_path / "other"
    other.mkdir()
    cv2.imwrite(str(other / "a.png"), cv2.imread(str(next(frames.iterdir()))))
    expect(6, "toy", other, "--out", toy_work, "-q", command=TOY, words=("--force",))
    expect(9, "detect", frames, "--out", tmp_path / "w9", "--models-dir", tmp_path / "empty")
    (tmp_path / "model.npz").write_bytes(b"garbage")
    expect(10, "export", fit_work, "--to", tmp_path / "x.json", "--model", tmp_path / "model.npz")
    expect(11, "fit", toy_work, "-q")
    (toy_work / "toy" / "000003.npz").unlink()
    expect(12, "status", toy_work)
    (tmp_path / "gt.npz").write_bytes(b"junk")
    expect(15, "eval", fit_work, "--gt", tmp_path / "gt.npz")
    try:
        import bpy  # noqa: F401
    except ImportError:
        expect(16, "export", fit_work, "--to", tmp_path / "x.fbx", "-q")
    else:
        seen[16] = "(bpy installed here)"

    import monocap.io.workdir as workdir
    import monocap.nets.fetch as fetch

    failed = subprocess.CompletedProcess([], 1, "", "ERROR: no network")
    monkeypatch.setattr(fetch.subprocess, "run", lambda *a, **k: failed)
    expect(14, "models", "fetch", "--models-dir", tmp_path / "m14")

    for code, errno_ in ((7, errno.EACCES), (8, errno.ENOSPC)):
        monkeypatch.setattr(workdir, "write_npz", _broken_writer(errno_))
        expect(code, "toy", frames, "--out", tmp_path / f"w{code}", "-q", command=TOY)
    monkeypatch.undo()

    import monocap.export.video as video

    class Dropping:  # opens, writes nothing: OpenCV's writer on a full disk or bad codec
        def __init__(self, *a):
            Path(a[0]).write_bytes(b"")

        def isOpened(self):
            return True

        def write(self, image):
            pass

        def release(self):
            pass

    monkeypatch.setattr(video.cv2, "VideoWriter", Dropping)
    expect(1, "render", fit_work, "--to", tmp_path / "o.avi", "-q", words=("video writer",))
    monkeypatch.undo()

    import monocap.cli.status as status

    def bug(*a, **k):
        raise RuntimeError("a bug")

    monkeypatch.setattr(status, "stage_status", bug)
    expect(70, "status", toy_work)

    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(status, "stage_status", interrupt)
    expect(130, "status", toy_work)
    monkeypatch.undo()

    # Last: a failed recompute removes the old fit results, as it must.
    for f in (fit_work / "detect").glob("*.npz"):
        f.write_bytes(b"garbage")
    expect(13, "fit", fit_work, "-q", "--force", words=("none of the 6 frames",))
    assert not list((fit_work / "fit").glob("0*.npz"))
    assert set(seen) == set(documented_codes()), sorted(set(documented_codes()) - set(seen))


@pytest.mark.parametrize("cmd", ["status", "fit", "refine", "export", "render", "report", "eval"])
def test_a_missing_work_directory_is_exit_3(cmd: str, tmp_path: Path):
    args = [cmd, tmp_path / "none"]
    if cmd in ("export", "render"):
        args += ["--to", tmp_path / "x.json" if cmd == "export" else tmp_path / "x.avi"]
    assert_clean_failure(invoke(*args), 3)


@pytest.mark.parametrize(
    "option",
    ["plot --gt", "eval --gt", "fit --shape", "synth --joint-map", "synth --backgrounds"],
)
def test_a_missing_path_option_is_exit_3(option: str, fit_work: Path, tmp_path: Path):
    cmd, flag = option.split()
    target = fit_work if cmd != "synth" else tmp_path / "out"
    assert_clean_failure(invoke(cmd, target, flag, tmp_path / "missing"), 3, "not found")
