"""The remaining readers: refine, report, plot and eval on damaged results; synth's clip
and background inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from monocap.io.workdir import WorkDir

from .fuzzlib import (
    assert_clean_failure,
    assert_no_traceback,
    broken_bytes,
    invoke,
    png_header_only,
    snapshot,
)


def _damage(work: Path) -> dict[str, str]:
    """Break fit frame 2 (cut short) and detect frame 3 (garbage); returns the good rest."""
    wd = WorkDir(work)
    blob = wd.frame_path("fit", 2).read_bytes()
    wd.frame_path("fit", 2).write_bytes(blob[: len(blob) // 2])
    wd.frame_path("detect", 3).write_bytes(b"garbage")
    return snapshot(work)


def test_refine_on_damaged_results(fit_work: Path):
    _damage(fit_work)
    before = {i: WorkDir(fit_work).frame_path("fit", i).read_bytes() for i in (0, 1, 4, 5)}
    res = invoke("refine", fit_work, "-q", "--vertices", "300")
    assert_no_traceback(res)
    assert res.exit_code == 0, res.output
    wd = WorkDir(fit_work)
    assert {2, 3} <= set(wd.failed_indices("refine"))
    assert not {2, 3} & set(wd.frame_indices("refine"))
    assert {i: wd.frame_path("fit", i).read_bytes() for i in before} == before


def test_report_plot_and_self_eval_on_damaged_results(fit_work: Path, tmp_path: Path):
    before = _damage(fit_work)
    for args in (
        ("report", fit_work, "--to", tmp_path / "r.html", "--thumbs", "2"),
        ("plot", fit_work, "--out", tmp_path / "plots"),
        ("eval", fit_work, "--out", tmp_path / "self.json", "-q"),
    ):
        res = invoke(*args)
        assert_no_traceback(res)
        assert res.exit_code == 0, (args[0], res.output)
    assert snapshot(fit_work) == before


def test_synth_clip_and_backgrounds(tmp_path: Path):
    clip = tmp_path / "clip.npz"
    for what, data in list(broken_bytes(b"PK\x03\x04" + bytes(64)))[::2]:
        clip.write_bytes(data)
        res = invoke("synth", tmp_path / "o", "--motion", clip, "--frames", "2", "--size", "64x64")
        assert_clean_failure(res, 15), what
    np.savez(clip, theta=np.zeros((2, 3)))
    res = invoke("synth", tmp_path / "o", "--motion", clip, "--frames", "2", "--size", "64x64")
    assert_clean_failure(res, 15)
    bg = tmp_path / "bg"
    bg.mkdir()
    (bg / "a.png").write_bytes(b"not a png")
    res = invoke("synth", tmp_path / "o", "--backgrounds", bg, "--frames", "2", "--size", "64x64")
    assert_clean_failure(res, 5, "background")
    (bg / "a.png").write_bytes(png_header_only(20000, 20000))
    res = invoke("synth", tmp_path / "o", "--backgrounds", bg, "--frames", "2", "--size", "64x64")
    assert_clean_failure(res, 5, "too big")
    res = invoke("synth", tmp_path / "o", "--backgrounds", tmp_path / "nobg", "--frames", "2")
    assert_clean_failure(res, 3)
    assert not (tmp_path / "o" / "gt.npz").exists()
