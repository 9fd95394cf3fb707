"""Opening a source and a work directory for a stage (shared by every pipeline function)."""

from __future__ import annotations

from pathlib import Path

from monocap.camera import Intrinsics, default_intrinsics, focal_intrinsics, load_intrinsics
from monocap.errors import SourceUnreadable, WorkDirMismatch
from monocap.io.sources import open_source
from monocap.io.workdir import WorkDir
from monocap.stage import Shard, StageContext


def camera_from_options(
    focal: float | None, intrinsics: Path | None, size: tuple[int, int]
) -> Intrinsics | None:
    """The camera the user asked for, or None when they gave neither option."""
    if intrinsics is not None:
        return load_intrinsics(intrinsics)
    if focal is not None:
        return focal_intrinsics(focal, *size)
    return None


def model_label(model: str) -> str:
    """How results record the ``--model`` they were made with: its name, or the file's."""
    return model if model in ("default", "adam") else Path(model).name


def selection(start: int, end: int | None, step: int) -> dict:
    return {"start": start, "end": end, "step": step}


def context_for_source(
    source: str,
    out: Path,
    start: int = 0,
    end: int | None = None,
    step: int = 1,
    focal: float | None = None,
    intrinsics: Path | None = None,
    fps: float | None = None,
    force: bool = False,
    max_pixels: int | None = None,
) -> StageContext:
    """Open SOURCE and create or check the work directory ``out`` for it.

    ``max_pixels``: frames larger than this are refused before decoding (None: the default).
    """
    src = open_source(str(source), fps=fps, max_pixels=max_pixels)
    work = WorkDir(Path(out))
    camera = camera_from_options(focal, intrinsics, src.info.image_size)
    if camera is None and not work.has_meta():
        camera = default_intrinsics(*src.info.image_size)
    meta = work.init(src.info, camera, selection(start, end, step), force=force)
    return StageContext(work=work, meta=meta, source=src)


def context_for_work(work_dir: Path, needs_frames: bool = False) -> StageContext:
    """Open an existing work directory (and its source again when a stage needs frames)."""
    work = WorkDir(Path(work_dir))
    meta = work.read_meta()
    src = None
    if needs_frames:
        path = meta.source["path"]
        try:
            src = open_source(path, fps=meta.fps or None, max_pixels=meta.max_pixels)
        except SourceUnreadable as err:
            raise SourceUnreadable(f"the work directory's source cannot be opened: {err}") from err
        if src.info.fingerprint != meta.source["fingerprint"]:
            raise WorkDirMismatch(f"the source {path} changed since {work_dir} was made")
    return StageContext(work=work, meta=meta, source=src)


def frames_to_run(ctx: StageContext, shard: str | None) -> list[int]:
    """The work directory's selected frames, cut to this process's shard (``"K/N"``)."""
    return Shard.parse(shard).take(ctx.meta.selected())
