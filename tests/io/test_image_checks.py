"""Image frames: cut-short files, frames of another size and huge images are caught."""

from __future__ import annotations

import struct
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.errors import FrameError, UsageError
from monocap.io.imagefile import header_size, truncation
from monocap.io.sources import Frame, open_source
from monocap.io.workdir import WorkDir

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import toy_stage

runner = CliRunner()


def png_header_only(w: int, h: int) -> bytes:
    """A PNG whose header claims W x H (its data is one empty chunk)."""
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    idat = zlib.compress(b"\0" * (1 + 3 * w))  # one row, the rest missing
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_header_sizes(tmp_path: Path):
    img = np.zeros((37, 53, 3), np.uint8)
    for ext in (".png", ".jpg", ".bmp", ".webp"):
        ok, data = cv2.imencode(ext, img)
        assert ok
        assert header_size(data.tobytes()) == (53, 37), ext
        assert truncation(data.tobytes()) is None
    assert header_size(b"not an image") is None
    assert header_size(png_header_only(20000, 20000)) == (20000, 20000)


def test_truncated_jpeg_and_png_are_frame_errors(image_dir: Path, tmp_path: Path):
    rng = np.random.default_rng(0)
    noisy = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    jpg = cv2.imencode(".jpg", noisy)[1].tobytes()
    png = cv2.imencode(".png", noisy)[1].tobytes()
    (image_dir / "f3.png").unlink()
    (image_dir / "f3.jpg").write_bytes(jpg[: len(jpg) // 2])
    (image_dir / "f5.png").write_bytes(png[: len(png) - 20])
    src = open_source(image_dir)
    items = list(src.iter_frames(range(12)))
    bad = {i: str(x) for i, x in enumerate(items) if isinstance(x, FrameError)}
    assert set(bad) == {2, 4}
    assert "cut short" in bad[2] and "cut short" in bad[4]
    work = tmp_path / "work"
    res = runner.invoke(toy_stage.make_app(), ["toy", str(image_dir), "--out", str(work), "-q"])
    assert res.exit_code == 0
    wd = WorkDir(work)
    assert wd.failed_indices("toy") == [2, 4] and len(wd.frame_indices("toy")) == 10


def test_a_frame_of_another_size_is_a_clear_frame_error(image_dir: Path):
    cv2.imwrite(str(image_dir / "f7.png"), np.zeros((96, 128, 3), np.uint8))
    items = list(open_source(image_dir).iter_frames([5, 6, 7]))
    assert isinstance(items[0], Frame) and isinstance(items[2], Frame)
    assert isinstance(items[1], FrameError) and "is 128x96, the sequence 64x48" in str(items[1])


def test_pixel_limit_before_decoding(tmp_path: Path):
    d = tmp_path / "big"
    d.mkdir()
    (d / "a.png").write_bytes(png_header_only(20000, 20000))
    with pytest.raises(UsageError, match="--max-pixels"):
        open_source(d)
    res = runner.invoke(toy_stage.make_app(), ["toy", str(d), "--out", str(tmp_path / "w")])
    assert res.exit_code == 2 and res.output.count("\n") == 1
    cv2.imwrite(str(d / "a.png"), np.zeros((1200, 1000, 3), np.uint8))
    with pytest.raises(UsageError, match="1000x1200"):
        open_source(d, max_pixels=1_000_000)
    assert open_source(d, max_pixels=2_000_000).info.image_size == (1000, 1200)


def test_a_huge_frame_later_in_the_folder_is_not_decoded(image_dir: Path):
    (image_dir / "f9.png").write_bytes(png_header_only(20000, 20000))
    item = next(iter(open_source(image_dir).iter_frames([8])))
    assert isinstance(item, FrameError) and "over the limit" in str(item)
