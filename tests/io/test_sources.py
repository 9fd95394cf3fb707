from pathlib import Path

import cv2
import numpy as np
import pytest

from monocap.errors import FrameError, NoFrames, SourceNotFound, SourceUnreadable, UsageError
from monocap.io.sources import Frame, natural_key, open_source, select


def test_natural_sort_orders_numbers_by_value():
    names = ["f10.png", "f2.png", "f1.png", "F3.png"]
    assert sorted(names, key=natural_key) == ["f1.png", "f2.png", "F3.png", "f10.png"]


def test_image_dir_in_natural_order_and_streamed(image_dir: Path):
    src = open_source(image_dir)
    assert src.info.kind == "images"
    assert src.info.frame_count == 12
    assert src.info.image_size == (64, 48)
    assert [src.frame_name(i) for i in range(3)] == ["f1.png", "f2.png", "f3.png"]
    frames = list(src.iter_frames([0, 10]))
    assert [f.index for f in frames] == [0, 10]
    assert frames[1].name == "f11.png"
    assert frames[1].image.shape == (48, 64, 3)


def test_glob_source(image_dir: Path):
    src = open_source(str(image_dir / "f1*.png"))
    assert [src.frame_name(i) for i in range(src.info.frame_count)] == [
        "f1.png",
        "f10.png",
        "f11.png",
        "f12.png",
    ]


def test_video_source_streams_selected_frames(video: Path):
    src = open_source(video)
    assert src.info.kind == "video"
    assert src.info.frame_count == 20
    assert src.info.fps == pytest.approx(25.0)
    frames = list(src.iter_frames([3, 7, 8]))
    assert [f.index for f in frames] == [3, 7, 8]
    assert all(isinstance(f, Frame) for f in frames)
    assert frames[1].time == pytest.approx(7 / 25.0)
    # Each frame's colour encodes its index: the decoded one must be frame 7, not 6 or 8.
    blue = [float(np.median(f.image[30:, :, 0])) for f in frames]
    assert blue == pytest.approx([10 + 21, 10 + 49, 10 + 56], abs=4)


def test_windows_read_one_after_another_are_the_frames_of_one_read(video: Path):
    # Each iteration goes on where the previous complete one stopped (refine's windows);
    # one that starts earlier, or follows an abandoned one, opens the video anew.
    def index_of(frame: Frame) -> int:
        return round((float(np.median(frame.image[30:, :, 0])) - 10) / 7)

    src = open_source(video)
    windows = [[0, 1, 2], [2, 3, 5], [6, 9], [4, 8], [15, 16, 17]]
    for window in windows:
        assert [index_of(f) for f in src.iter_frames(window)] == window
    partial = src.iter_frames([10, 11, 12])
    assert index_of(next(partial)) == 10
    partial.close()
    assert [index_of(f) for f in src.iter_frames([11, 13])] == [11, 13]


def test_video_past_the_end_yields_frame_errors(video: Path):
    src = open_source(video)
    items = list(src.iter_frames([19, 25]))
    assert isinstance(items[0], Frame)
    assert isinstance(items[1], FrameError)


def test_selection():
    assert select(10, 2, 8, 3) == [2, 5]
    assert select(5) == [0, 1, 2, 3, 4]
    with pytest.raises(NoFrames):
        select(5, start=7)
    with pytest.raises(UsageError):
        select(5, step=0)


def test_bad_sources(tmp_path: Path):
    with pytest.raises(SourceNotFound):
        open_source(tmp_path / "nope.mp4")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("no images")
    with pytest.raises(NoFrames):
        open_source(empty)
    with pytest.raises(NoFrames):
        open_source(str(tmp_path / "*.png"))
    fake = tmp_path / "fake.mp4"
    fake.write_bytes(b"this is not a video" * 100)
    with pytest.raises(SourceUnreadable):
        open_source(fake)


def test_corrupt_image_is_a_frame_error(image_dir: Path):
    (image_dir / "f5.png").write_bytes(b"\x89PNG broken")
    src = open_source(image_dir)
    items = list(src.iter_frames(range(12)))
    assert isinstance(items[4], FrameError)
    assert sum(isinstance(i, Frame) for i in items) == 11


def test_frame_fingerprint_follows_content(image_dir: Path):
    src = open_source(image_dir)
    before = src.frame_fingerprint(2)
    cv2.imwrite(str(image_dir / "f3.png"), np.zeros((48, 64, 3), np.uint8))
    assert open_source(image_dir).frame_fingerprint(2) != before
