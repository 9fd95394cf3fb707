"""Shared fixtures: synthetic image folders and videos made by the tests themselves."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

# Shared helper modules at the top of tests/ (synthetic_work, toy_stage) import by name.
sys.path.insert(0, str(Path(__file__).resolve().parent))


def frame_image(i: int, size: tuple[int, int] = (64, 48)) -> np.ndarray:
    """A (H, W, 3) uint8 BGR frame whose colour encodes ``i``, with a moving square."""
    w, h = size
    img = np.full((h, w, 3), (10 + 7 * i % 240, 200 - 3 * i % 180, 60), np.uint8)
    x = (5 * i) % (w - 10)
    img[10:20, x : x + 10] = 255
    return img


@pytest.fixture
def image_dir(tmp_path: Path) -> Path:
    """12 PNG frames named f1.png ... f12.png (natural order differs from lexical)."""
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(12):
        cv2.imwrite(str(d / f"f{i + 1}.png"), frame_image(i))
    return d


@pytest.fixture
def video(tmp_path: Path) -> Path:
    """A 20-frame 25 fps MJPG AVI of :func:`frame_image` frames."""
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (64, 48))
    assert writer.isOpened()
    for i in range(20):
        writer.write(frame_image(i))
    writer.release()
    return path


@pytest.fixture(scope="session")
def default_models() -> Path:
    """The models folder `make install` filled; the test is skipped, saying so, without it."""
    from monocap.errors import BadModelFile
    from monocap.nets.store import read_manifest, resolve_models_dir

    folder = resolve_models_dir(None)
    try:
        read_manifest(folder)
    except BadModelFile:
        pytest.skip(f"no default networks in {folder}: run `make install`")
    return folder


@pytest.fixture
def kill_when_written():
    """``kill(proc, folder, pattern, count)``: SIGKILL ``proc`` once ``count`` files match."""
    import signal
    import time

    def kill(proc, folder: Path, pattern: str, count: int, timeout: float = 120.0) -> int:
        deadline = time.monotonic() + timeout
        while len(list(folder.glob(pattern))) < count and time.monotonic() < deadline:
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        return len(list(folder.glob(pattern)))

    return kill
