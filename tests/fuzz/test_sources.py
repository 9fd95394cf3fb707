"""Source frames broken on disk: images of every kind of damage, videos that are no videos."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from monocap.io.workdir import WorkDir

from .conftest import TOY
from .fuzzlib import assert_clean_failure, assert_no_traceback, broken_bytes, invoke


def test_broken_images_fail_their_frame_only(toy_work: Path, noisy_png: bytes):
    frames = toy_work.parent / "frames"
    jpg = cv2.imencode(".jpg", cv2.imdecode(np.frombuffer(noisy_png, np.uint8), 1))[1].tobytes()
    names = sorted(p.name for p in frames.iterdir())
    cases = list(broken_bytes(noisy_png))[:5] + [("jpeg cut short", jpg[: len(jpg) * 2 // 3])]
    for (what, data), name in zip(cases, names[1:], strict=False):
        target = frames / name
        if what == "jpeg cut short":
            target.unlink()
            target = target.with_suffix(".jpg")
        target.write_bytes(data)
    keep = (frames / names[0]).read_bytes()
    res = invoke("toy", frames, "--out", toy_work, "-q", "--force", command=TOY)
    assert res.exit_code == 0, res.output
    wd = WorkDir(toy_work)
    assert wd.frame_indices("toy") == [0, 7]
    assert wd.failed_indices("toy") == [1, 2, 3, 4, 5, 6]
    assert (frames / names[0]).read_bytes() == keep


def test_a_folder_of_nothing_but_broken_images(tmp_path: Path, noisy_png: bytes):
    d = tmp_path / "frames"
    d.mkdir()
    for i, (_, data) in enumerate(broken_bytes(noisy_png)):
        (d / f"{i}.png").write_bytes(data)
    assert_clean_failure(invoke("toy", d, "--out", tmp_path / "w", command=TOY), 4)
    (tmp_path / "empty").mkdir()
    assert_clean_failure(invoke("toy", tmp_path / "empty", "--out", tmp_path / "w", command=TOY), 4)
    assert_clean_failure(invoke("toy", tmp_path / "none", "--out", tmp_path / "w", command=TOY), 3)
    assert not (tmp_path / "w").exists()


def test_videos_that_are_no_videos(video: Path, tmp_path: Path):
    good = video.read_bytes()
    for what, data in broken_bytes(good):
        clip = tmp_path / "clip.avi"
        clip.write_bytes(data)
        res = invoke("toy", clip, "--out", tmp_path / "w", "-q", "--force", command=TOY)
        assert_no_traceback(res)
        # A cut-short video keeps the frames it still holds; none readable is exit 5.
        assert res.exit_code in (0, 5), (what, res.output)
        if res.exit_code == 5:
            assert_clean_failure(res, 5)
