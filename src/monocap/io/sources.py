"""Frame sources: a video file, a directory of images, or a glob, streamed frame by frame.

A source knows its frames by *source index* (the frame's position in the video, or in the
naturally sorted image list); that index names every per-frame file in the work directory.
Frames are decoded one at a time, so a long video is never held in memory.
"""

from __future__ import annotations

import glob as globlib
import hashlib
import logging
import math
import re
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monocap.errors import FrameError, NoFrames, SourceNotFound, SourceUnreadable, UsageError
from monocap.io.imagefile import DEFAULT_MAX_PIXELS, header_size, truncation

log = logging.getLogger(__name__)

# A video claiming more frames than this is counted by decoding (see workdir.MAX_FRAMES).
MAX_FRAMES = 10_000_000
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
_GLOB_CHARS = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class SourceInfo:
    """What a source is, as recorded in ``meta.json``.

    ``image_size`` is (W, H) pixels of the first readable frame; ``fps`` is the video's rate
    (images: 0.0 unless given); ``fingerprint`` identifies the content cheaply.
    """

    kind: str  # "video" | "images"
    path: str
    frame_count: int
    fps: float
    image_size: tuple[int, int]
    fingerprint: str


@dataclass(frozen=True)
class Frame:
    """One decoded frame: ``image`` is ``(H, W, 3) uint8`` BGR; ``time`` in seconds."""

    index: int
    name: str
    time: float
    image: np.ndarray


def natural_key(name: str) -> list:
    """Sort key that orders ``f2.png`` before ``f10.png``."""
    return [int(tok) if tok.isdigit() else tok.lower() for tok in re.split(r"(\d+)", name)]


def select(count: int, start: int = 0, end: int | None = None, step: int = 1) -> list[int]:
    """Source indices chosen by ``--start/--end/--step`` (end exclusive, like a slice)."""
    if step < 1:
        raise UsageError(f"--step must be >= 1, not {step}")
    if start < 0 or (end is not None and end < 0):
        raise UsageError("--start and --end must be >= 0")
    chosen = list(range(count)[start:end:step])  # the range is cut before it is a list
    if not chosen:
        raise NoFrames(
            f"the frame selection start={start} end={end} step={step} is empty "
            f"(the source has {count} frames)"
        )
    return chosen


def _file_digest(path: Path, chunk: int = 1 << 20) -> str:
    """sha256 of the first and last MiB and the size: cheap, and changes with the content."""
    h = hashlib.sha256()
    size = path.stat().st_size
    h.update(str(size).encode())
    with path.open("rb") as fh:
        h.update(fh.read(chunk))
        if size > chunk:
            fh.seek(max(size - chunk, chunk))
            h.update(fh.read(chunk))
    return h.hexdigest()[:16]


class FrameSource(ABC):
    """A sequence of frames with its :class:`SourceInfo`."""

    info: SourceInfo

    @abstractmethod
    def frame_name(self, index: int) -> str:
        """A human-readable name of frame ``index`` (file name, or ``video#index``)."""

    def frame_fingerprint(self, index: int) -> str:
        """Identity of one frame's input, for resume checks."""
        return f"{self.info.fingerprint}:{index}"

    @abstractmethod
    def iter_frames(self, indices: Sequence[int]) -> Iterator[Frame | FrameError]:
        """Yield the chosen frames in increasing order; an unreadable one yields a FrameError."""


class ImageFolderSource(FrameSource):
    """Images named by a directory or a glob, in natural sort order.

    Every image is checked before it is decoded (its header's size against ``max_pixels``)
    and after (cut short, or another size than the sequence's first frame: a FrameError).
    """

    def __init__(
        self,
        files: Sequence[Path],
        label: str,
        fps: float = 0.0,
        max_pixels: int = DEFAULT_MAX_PIXELS,
    ) -> None:
        self.files = list(files)
        self.max_pixels = int(max_pixels)
        size = None
        for path in self.files:
            size = self._size_of(path)
            if size is not None:
                break
        if size is None:
            raise NoFrames(f"none of the {len(self.files)} images in {label} can be read")
        digest = hashlib.sha256()
        for path in self.files:
            st = path.stat()
            digest.update(f"{path.name}\0{st.st_size}\n".encode())
        self.info = SourceInfo(
            kind="images",
            path=label,
            frame_count=len(self.files),
            fps=float(fps),
            image_size=size,
            fingerprint=digest.hexdigest()[:16],
        )

    def _size_of(self, path: Path) -> tuple[int, int] | None:
        """(W, H) of a readable image (decoding only when the header says nothing)."""
        try:
            data = path.read_bytes()
        except OSError:
            return None
        if truncation(data) is not None:
            return None
        size = header_size(data)
        if size is not None:
            _check_pixels(size, path.name, self.max_pixels)  # before the decode, not after
        image = self._decode(path, data)
        if image is None:
            return None
        return int(image.shape[1]), int(image.shape[0])

    def _decode(self, path: Path, data: bytes) -> np.ndarray | None:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is not None:
            _check_pixels((image.shape[1], image.shape[0]), path.name, self.max_pixels)
        return image

    def frame_name(self, index: int) -> str:
        return self.files[index].name

    def frame_fingerprint(self, index: int) -> str:
        return f"{self.files[index].name}:{_file_digest(self.files[index])}"

    def read(self, index: int) -> Frame | FrameError:
        """Frame ``index``, or a FrameError saying why it cannot be used."""
        path = self.files[index]
        try:
            data = path.read_bytes()
        except OSError as err:
            return FrameError(f"cannot read image {path.name}: {err.strerror or err}")
        cut = truncation(data)
        if cut is not None:
            return FrameError(f"image {path.name}: {cut}")
        size = header_size(data)
        try:
            if size is not None:
                _check_pixels(size, path.name, self.max_pixels)
            image = self._decode(path, data)
        except UsageError as err:
            return FrameError(str(err))
        if image is None:
            return FrameError(f"cannot read image {path.name}")
        got = (int(image.shape[1]), int(image.shape[0]))
        if got != self.info.image_size:
            w, h = self.info.image_size
            return FrameError(
                f"image {path.name} is {got[0]}x{got[1]}, the sequence {w}x{h} "
                "(one camera per sequence: give frames of one size)"
            )
        t = index / self.info.fps if self.info.fps > 0 else 0.0
        return Frame(index=index, name=path.name, time=t, image=image)

    def iter_frames(self, indices: Sequence[int]) -> Iterator[Frame | FrameError]:
        for index in sorted(indices):
            yield self.read(index)


def _check_pixels(size: tuple[int, int], name: str, max_pixels: int) -> None:
    w, h = size
    if w * h > max_pixels:
        raise UsageError(
            f"image {name} is {w}x{h} ({w * h / 1e6:.0f} MP), over the limit of "
            f"{max_pixels / 1e6:g} MP; raise it with --max-pixels if that is right"
        )


def count_video_frames(path: Path) -> int:
    """Frames of a video counted by grabbing each (a container's own count can be wrong)."""
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.grab():
        n += 1
    cap.release()
    return n


_KEPT_LOCK = threading.Lock()  # VideoSource's kept capture, taken and left by iterations


class VideoSource(FrameSource):
    """A video file decoded by OpenCV, streamed; skipped frames are grabbed, not decoded."""

    def __init__(
        self, path: Path, fps: float | None = None, max_pixels: int = DEFAULT_MAX_PIXELS
    ) -> None:
        self.path = path
        cap = cv2.VideoCapture(str(path))
        try:
            if not cap.isOpened():
                raise SourceUnreadable(f"cannot open video {path}")
            w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
            _check_pixels((w, h), path.name, max_pixels)
            ok, first = cap.read()
            if not ok or first is None:
                raise SourceUnreadable(f"cannot decode any frame of video {path}")
            fps = float(fps or cap.get(cv2.CAP_PROP_FPS) or 0.0)
            if not (math.isfinite(fps) and 0 <= fps < 1e6):
                fps = 0.0  # a container's nonsense rate: unknown, as for images
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        finally:
            cap.release()
        if count <= 0 or count > MAX_FRAMES:
            count = count_video_frames(path)
        self.info = SourceInfo(
            kind="video",
            path=str(path),
            frame_count=count,
            fps=fps,
            image_size=(int(first.shape[1]), int(first.shape[0])),
            fingerprint=_file_digest(path),
        )

    def frame_name(self, index: int) -> str:
        return f"{self.path.name}#{index}"

    def iter_frames(self, indices: Sequence[int]) -> Iterator[Frame | FrameError]:
        wanted = sorted(set(indices))
        if not wanted:
            return
        cap, pos = self._capture(wanted[0])
        clean = False
        try:
            # Seeking is not frame-exact in every container: grab forward instead (no decode).
            for index in wanted:
                while pos < index:
                    if not cap.grab():
                        break
                    pos += 1
                ok, image = cap.read() if pos == index else (False, None)
                pos += 1
                if not ok or image is None:
                    yield FrameError(f"cannot decode frame {index} of {self.path.name}")
                    continue
                t = index / self.info.fps if self.info.fps > 0 else 0.0
                yield Frame(index=index, name=self.frame_name(index), time=t, image=image)
            clean = True
        finally:
            if clean:
                self._keep(cap, pos)
            else:
                cap.release()

    def _capture(self, first: int) -> tuple[cv2.VideoCapture, int]:
        """An open capture and its position: the one the last complete iteration left, when
        it stands at or before ``first`` (refine reads window after window: each goes on
        where the last stopped instead of grabbing again from frame 0), else a new one."""
        with _KEPT_LOCK:
            kept, self._kept = getattr(self, "_kept", None), None
        if kept is not None and kept[1] <= first:
            return kept
        if kept is not None:
            kept[0].release()
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise SourceUnreadable(f"cannot open video {self.path}")
        return cap, 0

    def _keep(self, cap: cv2.VideoCapture, pos: int) -> None:
        with _KEPT_LOCK:
            old, self._kept = getattr(self, "_kept", None), (cap, pos)
        if old is not None:
            old[0].release()


_LAST_VIDEO: list[tuple[tuple, VideoSource]] = []  # the one video source kept (see _video)


def _video(path: Path, fps: float | None, max_pixels: int) -> VideoSource:
    """The video source of the last call when it is the same file, unchanged (device, inode,
    size, mtime) and opened alike, else a new one. ``monocap run --jobs`` opens the source
    once per refine chunk in each worker: a new source would hash the file and decode from
    frame 0 up to every window's start, so a long clip cost time quadratic in its length;
    the kept one goes on from where its last window ended (:meth:`VideoSource._capture`)."""
    st = path.stat()
    key = (str(path.resolve()), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, fps, max_pixels)
    with _KEPT_LOCK:
        if _LAST_VIDEO and _LAST_VIDEO[0][0] == key:
            return _LAST_VIDEO[0][1]
    source = VideoSource(path, fps, max_pixels)
    if time.time_ns() - st.st_mtime_ns > 100_000_000:  # file times tick coarsely (npz.py)
        with _KEPT_LOCK:
            _LAST_VIDEO[:] = [(key, source)]
    return source


def open_source(
    spec: str | Path, fps: float | None = None, max_pixels: int | None = None
) -> FrameSource:
    """Open SOURCE: a video file, a directory of images, or a glob pattern of images.

    ``fps`` must be finite and >= 0 when given (0: unknown); frames above ``max_pixels`` (default
    DEFAULT_MAX_PIXELS) are refused before they are decoded.
    """
    if fps is not None and not (math.isfinite(fps) and 0 <= fps < 1e6):
        raise UsageError(f"--fps must be a positive number (0: unknown), not {fps}")
    limit = DEFAULT_MAX_PIXELS if max_pixels is None else int(max_pixels)
    if limit < 1:
        raise UsageError(f"--max-pixels must be positive, not {max_pixels}")
    text = str(spec)
    path = Path(text).expanduser()
    if path.is_dir():
        files = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
        if not files:
            raise NoFrames(f"no images ({', '.join(IMAGE_SUFFIXES)}) in directory {path}")
        files.sort(key=lambda p: natural_key(p.name))
        return ImageFolderSource(files, str(path), fps or 0.0, limit)
    if path.is_file():
        if path.suffix.lower() in IMAGE_SUFFIXES:
            return ImageFolderSource([path], str(path), fps or 0.0, limit)
        return _video(path, fps, limit)
    if _GLOB_CHARS.search(text):
        matches = [Path(m) for m in globlib.glob(str(path))]
        files = [p for p in matches if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
        if not files:
            raise NoFrames(f"the pattern {text} matches no images")
        files.sort(key=lambda p: natural_key(str(p)))
        return ImageFolderSource(files, text, fps or 0.0, limit)
    raise SourceNotFound(f"no such file or directory: {text}")
