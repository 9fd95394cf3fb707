"""Writing user-named outputs safely: never over the work directory, whole or not at all.

Every command that writes a file or folder the user named (``export``, ``render``,
``report``, ``synth``) goes through here:

- :func:`refuse_own_paths` rejects a target that is the work directory's own (meta.json,
  a stage folder, the folder itself or one above it) or the source being captured;
- :func:`staged_file` writes to a temporary name beside the target and renames it into
  place only when the writer finished and its result checked out, so a failed or killed
  write leaves the previous file untouched;
- :func:`staged_folder` does the same for a folder of per-frame files, replacing the whole
  folder, so a shorter sequence leaves no frames of an older one behind. It refuses to
  replace a folder that holds anything but files it would write itself.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2

from monocap.errors import DiskFull, MonocapError, UsageError
from monocap.io.sources import IMAGE_SUFFIXES
from monocap.io.workdir import META_NAME, WorkDir

log = logging.getLogger(__name__)

# Files in the work directory's top folder that commands other than the stages write.
OWN_FILES = (META_NAME, "eval.json")


def _resolved(path: Path) -> Path:
    return Path(os.path.abspath(Path(path).expanduser())).resolve(strict=False)


def refuse_own_paths(target: Path, work: WorkDir, source: str | None = None) -> None:
    """UsageError when writing ``target`` (a file, or a folder) would overwrite WORK's files.

    ``source`` is meta.json's source path: a capture must not overwrite its own input.
    """
    t = _resolved(target)
    root = _resolved(work.root)
    what = None
    if t == root or t in root.parents:
        what = "the work directory itself"
    elif t.parent == root and (t.name in OWN_FILES or t.name in _stage_names(work)):
        what = f"the work directory's {t.name}"
    elif root in t.parents:
        top = t.relative_to(root).parts[0]
        if top in _stage_names(work):
            what = f"the work directory's {top}/ results"
    if what is None and source:
        src = _resolved(Path(source))
        if t == src or (src.is_dir() and t.parent == src and t.suffix.lower() in IMAGE_SUFFIXES):
            what = "the source being captured"
    if what is not None:
        raise UsageError(f"--to {target}: refusing to overwrite {what}; choose another path")


def _stage_names(work: WorkDir) -> set[str]:
    names = {"detect", "fit", "refine"}
    if work.root.is_dir():
        names.update(work.stages())
    return names


@contextmanager
def staged_file(target: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target`` (same suffix); rename it over on success.

    The caller writes the temporary path completely and checks it; any exception leaves
    ``target`` as it was and removes the temporary file.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o644)  # mkstemp makes 0600; outputs are meant to be shared
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextmanager
def staged_folder(target: Path, ours: Callable[[str], bool]) -> Iterator[Path]:
    """Yield an empty temporary folder beside ``target``; on success it becomes ``target``.

    An existing ``target`` is replaced only when every entry in it passes ``ours`` (a file
    name this writer makes); otherwise UsageError before anything is written.
    """
    target = Path(target)
    if target.exists():
        if not target.is_dir():
            raise UsageError(f"--to: {target} exists and is not a folder")
        foreign = [p.name for p in target.iterdir() if not (p.is_file() and ours(p.name))]
        if foreign:
            raise UsageError(
                f"--to: {target} holds other files ({', '.join(sorted(foreign)[:3])}"
                f"{', ...' if len(foreign) > 3 else ''}); give a new or empty folder"
            )
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o755)
        old = None
        if target.exists():
            old = Path(
                tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent)
            )
            os.replace(target, old / target.name)
        os.replace(tmp, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


LOW_SPACE = 64 << 20  # bytes: below this, a failed write is put down to a full disk


def check_video(path: Path, count: int, target: Path) -> None:
    """Raise unless the video at ``path`` holds ``count`` frames (OpenCV's writer fails
    silently, e.g. on a full disk); ``target`` names it in the message."""
    cap = cv2.VideoCapture(str(path))
    try:
        got = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    finally:
        cap.release()
    if got == count:
        return
    if shutil.disk_usage(Path(path).parent).free < LOW_SPACE:
        raise DiskFull(f"no space left on device while writing {target}")
    raise MonocapError(
        f"OpenCV's video writer failed: {target} would hold {got} of {count} frames "
        "(not written); try another format or PNG frames"
    )


def frame_files(*suffixes: str, extra: tuple[str, ...] = ()) -> Callable[[str], bool]:
    """``ours`` for :func:`staged_folder`: ``NNNNNN.<suffix>`` files and the ``extra`` names."""
    pattern = re.compile(r"^\d{6,}\.(" + "|".join(re.escape(s) for s in suffixes) + r")$")
    return lambda name: bool(pattern.match(name)) or name in extra
