"""The work directory: ``meta.json`` plus one folder of per-frame files per stage.

Layout (documented in ``docs/format.md``)::

    WORK/meta.json                source, fingerprint, frames, fps, size, camera, versions
    WORK/<stage>/NNNNNN.npz       one result per source frame index
    WORK/<stage>/NNNNNN.failed.json   a frame that could not be processed, and why

Every file is written atomically, so any number of processes (shards) can fill one work
directory without locks: each frame file has exactly one writer.
"""

from __future__ import annotations

import json
import logging
import os
import re
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from monocap import __version__
from monocap.camera import Intrinsics, check_intrinsics
from monocap.errors import (
    PermissionDenied,
    SourceNotFound,
    StageInputMissing,
    UsageError,
    WorkDirMismatch,
)
from monocap.io.imagefile import DEFAULT_MAX_PIXELS
from monocap.io.npz import from_json_field, read_npz, write_json_atomic, write_npz
from monocap.io.sources import MAX_FRAMES, SourceInfo, select

log = logging.getLogger(__name__)

# 2: detect records name the hands' fields after monocap.skeleton.Group (``L_hand_xy``;
# 1 had ``left_hand_xy``). A result of another schema is never current: its stage redoes it.
SCHEMA_VERSION = 2
META_NAME = "meta.json"
_FRAME_FILE = re.compile(r"^(\d{6,})\.npz$")
_FAILED_FILE = re.compile(r"^(\d{6,})\.failed\.json$")


@dataclass
class Meta:
    """Contents of ``meta.json``; ``frames`` is the selection (start, end, step) in use."""

    source: dict[str, Any]
    camera: Intrinsics
    frames: dict[str, Any]
    versions: dict[str, str] = field(default_factory=dict)
    failures: dict[str, dict[str, str]] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    @property
    def image_size(self) -> tuple[int, int]:
        """(W, H) in pixels."""
        w, h = self.source["image_size"]
        return int(w), int(h)

    @property
    def max_pixels(self) -> int:
        """The pixel limit to reopen the source with: its frames were accepted at this size."""
        w, h = self.image_size
        return max(DEFAULT_MAX_PIXELS, w * h)

    @property
    def fps(self) -> float:
        return float(self.source["fps"])

    @property
    def frame_count(self) -> int:
        return int(self.source["frame_count"])

    def selected(self) -> list[int]:
        """The source frame indices the work directory is meant to cover."""
        f = self.frames
        return select(self.frame_count, int(f["start"]), f["end"], int(f["step"]))

    def to_json(self) -> dict[str, Any]:
        return {
            "schema_version": self.schema_version,
            "source": self.source,
            "camera": self.camera.to_dict(),
            "frames": self.frames,
            "versions": self.versions,
            "failures": self.failures,
        }

    @staticmethod
    def from_json(d: dict[str, Any]) -> Meta:
        """Parse meta.json's object; ValueError naming the field when it is malformed."""
        check_meta(d)
        return Meta(
            source=d["source"],
            camera=Intrinsics.from_dict(d["camera"]),
            frames=d["frames"],
            versions=d.get("versions", {}),
            failures=d.get("failures", {}),
            schema_version=int(d.get("schema_version", 0)),
        )


# Bounds of meta.json's numbers: a longer source or a bigger frame is a broken file (at
# 30 fps, MAX_FRAMES is 3.9 days; MAX_SIDE is a 64k-pixel side).
MAX_SIDE = 65_536


def _int(value: Any, name: str, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an integer, not {value!r}")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{name} = {value} is out of range [{low}, {high}]")
    return value


def check_meta(d: Any) -> None:
    """ValueError naming the first malformed field of a meta.json object (docs/format.md)."""
    if not isinstance(d, dict):
        raise ValueError("meta.json must hold a JSON object")
    for key in ("source", "camera", "frames"):
        if not isinstance(d.get(key), dict):
            raise ValueError(f"{key} must be an object")
    src, frames = d["source"], d["frames"]
    if src.get("kind") not in ("video", "images"):
        raise ValueError(f"source.kind must be 'video' or 'images', not {src.get('kind')!r}")
    for key in ("path", "fingerprint"):
        if not isinstance(src.get(key), str) or not src[key]:
            raise ValueError(f"source.{key} must be a non-empty string")
    _int(src.get("frame_count"), "source.frame_count", 1, MAX_FRAMES)
    fps = src.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 <= fps < 1e6:
        raise ValueError(f"source.fps must be a number >= 0, not {fps!r}")
    size = src.get("image_size")
    if not isinstance(size, list) or len(size) != 2:
        raise ValueError(f"source.image_size must be [W, H], not {size!r}")
    for v, name in zip(size, ("W", "H"), strict=True):
        _int(v, f"source.image_size {name}", 1, MAX_SIDE)
    _int(frames.get("start"), "frames.start", 0)
    if "end" not in frames:
        raise ValueError("frames.end is missing (null selects up to the source's end)")
    if frames["end"] is not None:
        _int(frames["end"], "frames.end", 0)
    _int(frames.get("step"), "frames.step", 1)
    cam = d["camera"]
    for key in ("fx", "fy", "cx", "cy"):
        v = cam.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"camera.{key} must be a number, not {v!r}")
    try:
        check_intrinsics(Intrinsics.from_dict(cam), "camera")
    except UsageError as err:
        raise ValueError(str(err)) from err
    if not isinstance(cam.get("origin", ""), str):
        raise ValueError("camera.origin must be a string")
    for key in ("versions", "failures"):
        if not isinstance(d.get(key, {}), dict):
            raise ValueError(f"{key} must be an object")
    if not all(isinstance(v, str) for v in d.get("versions", {}).values()):
        raise ValueError("versions must map names to version strings")
    if not all(isinstance(v, dict) for v in d.get("failures", {}).values()):
        raise ValueError("failures must map each stage to an object")
    _int(d.get("schema_version", 0), "schema_version", 0)


def source_record(info: SourceInfo) -> dict[str, Any]:
    """The ``source`` block of meta.json."""
    return {
        "kind": info.kind,
        "path": info.path,
        "fingerprint": info.fingerprint,
        "frame_count": info.frame_count,
        "fps": info.fps,
        "image_size": list(info.image_size),
    }


class WorkDir:
    """Paths and small I/O helpers of one work directory."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    @property
    def meta_path(self) -> Path:
        return self.root / META_NAME

    def stage_dir(self, stage: str) -> Path:
        return self.root / stage

    def frame_path(self, stage: str, index: int) -> Path:
        return self.stage_dir(stage) / f"{index:06d}.npz"

    def failed_path(self, stage: str, index: int) -> Path:
        return self.stage_dir(stage) / f"{index:06d}.failed.json"

    # -- meta.json -------------------------------------------------------------------

    def has_meta(self) -> bool:
        return self.meta_path.is_file()

    def read_meta(self) -> Meta:
        """Load meta.json; a missing or unreadable one is a user error."""
        if not self.root.exists():
            raise SourceNotFound(f"no such work directory: {self.root}")
        if not self.meta_path.is_file():
            raise StageInputMissing(
                f"{self.root} is not a monocap work directory (no {META_NAME}); "
                "run `monocap detect SOURCE --out WORK` first"
            )
        try:
            return Meta.from_json(json.loads(self.meta_path.read_text()))
        except PermissionError as err:
            raise PermissionDenied(f"permission denied: {self.meta_path}") from err
        except (ValueError, KeyError, TypeError, RecursionError) as err:
            raise WorkDirMismatch(f"{self.meta_path} is corrupt or not monocap's: {err}") from err

    def write_meta(self, meta: Meta) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.meta_path, meta.to_json())

    def init(
        self,
        info: SourceInfo,
        camera: Intrinsics | None,
        frames: dict[str, Any],
        force: bool = False,
    ) -> Meta:
        """Create or check meta.json for ``info``; refuse another source unless ``force``.

        ``camera`` None keeps the recorded camera (or the caller's default on creation is
        passed explicitly). Returns the meta now on disk.
        """
        if self.root.exists() and not self.root.is_dir():
            raise UsageError(f"--out {self.root}: is a file, not a folder for the work directory")
        if self.has_meta():
            meta = self.read_meta()
            same = meta.source.get("fingerprint") == info.fingerprint
            if not same and not force:
                raise WorkDirMismatch(
                    f"{self.root} holds results of another source ({meta.source.get('path')}); "
                    "use another --out, or --force to start over"
                )
            changed = not same or (camera is not None and camera != meta.camera)
            changed = changed or meta.frames != frames
            if not changed:
                return meta
            meta.source = source_record(info)
            meta.camera = camera or meta.camera
            meta.frames = frames
            if not same:
                meta.failures = {}
        else:
            if camera is None:
                raise UsageError("a new work directory needs camera intrinsics")
            meta = Meta(source=source_record(info), camera=camera, frames=frames)
        meta.versions = {**meta.versions, "monocap": __version__}
        self.write_meta(meta)
        return meta

    # -- per-frame files ---------------------------------------------------------------

    def frame_indices(self, stage: str) -> list[int]:
        """Source indices with a result file in ``stage`` (not checked for validity)."""
        return self._scan(stage, _FRAME_FILE)

    def failed_indices(self, stage: str) -> list[int]:
        return self._scan(stage, _FAILED_FILE)

    def _scan(self, stage: str, pattern: re.Pattern[str]) -> list[int]:
        d = self.stage_dir(stage)
        if not d.is_dir():
            return []
        return sorted(int(m.group(1)) for p in d.iterdir() if (m := pattern.match(p.name)))

    def stages(self) -> list[str]:
        """Stage folders present, in pipeline order first, then any others by name.

        Another folder counts only when it holds per-frame files: plots/, an export's
        folder of meshes and the like are no stage.
        """
        order = ["detect", "fit", "refine"]
        present = [p.name for p in self.root.iterdir() if p.is_dir() and not p.name.startswith(".")]
        others = [
            s
            for s in sorted(present)
            if s not in order and (self.frame_indices(s) or self.failed_indices(s))
        ]
        return [s for s in order if s in present] + others

    def write_frame(self, stage: str, index: int, arrays: dict[str, Any]) -> None:
        """Write one frame's result atomically and clear an earlier failure record."""
        self.stage_dir(stage).mkdir(parents=True, exist_ok=True)
        write_npz(self.frame_path(stage, index), arrays)
        self.failed_path(stage, index).unlink(missing_ok=True)

    def discard_frame(self, stage: str, index: int) -> None:
        """Remove frame ``index``'s result of ``stage`` (a recompute failed: it is stale)."""
        self.frame_path(stage, index).unlink(missing_ok=True)

    def write_failure(self, stage: str, index: int, message: str) -> None:
        write_json_atomic(
            self.failed_path(stage, index),
            {"schema_version": SCHEMA_VERSION, "frame": index, "error": message},
        )

    def read_frame(
        self, stage: str, index: int, fields: tuple[str, ...] | None = None
    ) -> dict[str, np.ndarray] | None:
        """Load one frame's result, or None when absent or unreadable (corrupt, truncated)."""
        path = self.frame_path(stage, index)
        try:
            return read_npz(path, fields)
        except FileNotFoundError:
            return None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            log.warning("ignoring unreadable %s: %s", path, err)
            return None

    def read_current(
        self,
        stage: str,
        index: int,
        fields: tuple[str, ...] | None = None,
        fresh: Freshness | None = None,
    ) -> dict[str, np.ndarray] | None:
        """:meth:`read_frame`, but None for a stage's record that is out of date
        (:class:`Freshness`); a file without a fingerprint is not a stage's and is returned."""
        want = None if fields is None else (*fields, "fingerprint")
        data = self.read_frame(stage, index, want)
        if data is not None and "fingerprint" in data:
            if not (fresh or Freshness(self)).current(stage, index):
                log.info("%s frame %d is out of date (its inputs changed); not used", stage, index)
                return None
        return data

    def read_failure(self, stage: str, index: int) -> str | None:
        try:
            return str(json.loads(self.failed_path(stage, index).read_text())["error"])
        except (OSError, ValueError, KeyError):
            return None

    def record_failures(self, stage: str) -> None:
        """Refresh meta.json's failure summary of ``stage`` from the failure files."""
        meta = self.read_meta()
        failed = {f"{i:06d}": self.read_failure(stage, i) or "" for i in self.failed_indices(stage)}
        if meta.failures.get(stage, {}) != failed:
            meta.failures = {**meta.failures, stage: failed}
            self.write_meta(meta)


# The fields :class:`Freshness` reads of every frame file (a few bytes each).
HEAD_FIELDS = ("schema_version", "fingerprint", "upstream", "source_frame")


@dataclass(frozen=True)
class _Head:
    """What :class:`Freshness` needs of one record: whether its schema and fingerprint are
    a stage's (``valid``), its ``fingerprint`` (None when absent), ``source_frame`` (None
    when absent) and its upstream references ``(stage, index, fingerprint)`` (None when
    malformed; empty when the record has none)."""

    valid: bool
    fingerprint: str | None
    source_frame: str | None
    refs: tuple[tuple[str, int, str], ...] | None


def _parse_head(head: dict[str, np.ndarray]) -> _Head:
    fingerprint = str(head["fingerprint"]) if "fingerprint" in head else None
    valid = "schema_version" in head and fingerprint is not None
    try:
        valid = valid and int(head["schema_version"]) == SCHEMA_VERSION
    except (TypeError, ValueError):
        valid = False
    valid = valid and head["fingerprint"].dtype.kind == "U" and bool(fingerprint)
    source = str(head["source_frame"]) if "source_frame" in head else None
    refs: tuple[tuple[str, int, str], ...] | None = ()
    if "upstream" in head:
        try:
            upstream = from_json_field(head["upstream"])
            pairs = [(k.rsplit("/", 1), str(fp)) for k, fp in dict(upstream).items()]
            if all(len(r) == 2 and r[1].isdigit() for r, _ in pairs):
                refs = tuple((r[0], int(r[1]), fp) for r, fp in pairs)
            else:
                refs = None
        except (TypeError, ValueError, AttributeError):
            refs = None
    return _Head(valid, fingerprint, source, refs)


# Parsed heads by file identity (device, inode, size, mtime): a stage asks whether the same
# records are current many times per frame (refine: each fit record and its 9 lifter-window
# detections, 2 ms a question when read anew), and a rewritten file (atomic: a new inode)
# is parsed anew. Files modified within the last 0.1 s are not kept (read_npz's rule).
# Bounded (emptied when full), so memory does not grow with the clip: a stage's working set
# is its windows' few hundred records, and a refine head lists a whole window's inputs.
_HEADS: dict[tuple[int, int, int, int], _Head] = {}
_HEADS_MAX = 4096
_SETTLE_NS = 100_000_000


def _identity(path: str) -> tuple[int, int, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


class Freshness:
    """Which frame results are current, without the stages' settings (``status``, export).

    A result is current when its file loads, has this schema and a fingerprint, was made
    from the source frame the source holds now (``source_frame``, when ``source_frame_of``
    can tell) and from earlier-stage results that are still on disk with the fingerprints
    it recorded (``upstream``), each of them current in turn. A result whose stage settings
    changed is not caught here (only the stage knows its settings); rerunning it is.
    """

    def __init__(
        self,
        work: WorkDir,
        source_frame_of: Callable[[int], str] | None = None,
        known: dict[tuple[str, int], bool] | None = None,
    ) -> None:
        """``source_frame_of(index) -> str`` gives the source frame's fingerprint now;
        ``known`` is a cache of answers to share between checkers of one run."""
        self.work = work
        self.source_frame_of = source_frame_of
        self._known: dict[tuple[str, int], bool] = {} if known is None else known
        self._root = os.fspath(work.root)

    def current(self, stage: str, index: int) -> bool:
        key = (stage, index)
        if key not in self._known:
            self._known[key] = False  # a cycle of upstream references is never current
            self._known[key] = self._check(stage, index)
        return self._known[key]

    def _head(self, stage: str, index: int) -> _Head | None:
        """The record's head, None when it is absent or unreadable."""
        # WorkDir.frame_path as a plain string: pathlib's joins were half of a cached answer.
        path = os.path.join(self._root, stage, f"{index:06d}.npz")
        before = _identity(path)
        if before is None:
            return None
        got = _HEADS.get(before)
        if got is not None:
            return got
        head = self.work.read_frame(stage, index, HEAD_FIELDS)
        if head is None:
            return None
        got = _parse_head(head)
        # Kept only when the file read is the one identified (no rewrite in between).
        if before == _identity(path) and time.time_ns() - before[3] > _SETTLE_NS:
            if len(_HEADS) >= _HEADS_MAX:
                _HEADS.clear()
            _HEADS[before] = got
        return got

    def _check(self, stage: str, index: int) -> bool:
        head = self._head(stage, index)
        if head is None or not head.valid or head.refs is None:
            return False
        if head.source_frame is not None and self.source_frame_of is not None:
            if head.source_frame != self.source_frame_of(index):
                return False
        for ref_stage, ref_index, fp in head.refs:
            got = self._head(ref_stage, ref_index)
            if got is None or got.fingerprint != fp:
                return False
            if not self.current(ref_stage, ref_index):
                return False
        return True
        try:
            upstream = from_json_field(head["upstream"])
            refs = [(k.rsplit("/", 1), str(fp)) for k, fp in dict(upstream).items()]
        except (TypeError, ValueError, AttributeError):
            return False
        for ref, fp in refs:
            if len(ref) != 2 or not ref[1].isdigit():
                return False
            got = self.work.read_frame(ref[0], int(ref[1]), ("fingerprint",))
            if got is None or str(got.get("fingerprint")) != fp:
                return False
            if not self.current(ref[0], int(ref[1])):
                return False
        return True


def valid_frame(data: dict[str, np.ndarray] | None, fingerprint: str) -> bool:
    """True when a loaded frame file has the current schema and ``fingerprint``."""
    if data is None or "schema_version" not in data or "fingerprint" not in data:
        return False
    return int(data["schema_version"]) == SCHEMA_VERSION and str(data["fingerprint"]) == fingerprint
