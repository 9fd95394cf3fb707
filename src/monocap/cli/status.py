"""``monocap status WORK``: frames done, failed and missing per stage."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import typer

from monocap.cli.common import WorkArg
from monocap.cli.errors import handle_errors
from monocap.errors import Incomplete, MonocapError
from monocap.io.sources import open_source
from monocap.io.workdir import Freshness, Meta, WorkDir


@dataclass(frozen=True)
class StageStatus:
    """Counts over the work directory's selected frames for one stage.

    ``missing`` includes the ``stale`` frames: a file that is unreadable, of another schema,
    or made from inputs that changed since (see :class:`monocap.io.workdir.Freshness`).
    """

    stage: str
    done: int
    failed: int
    missing: int
    stale: int = 0
    # Several people (docs/multi.md): (track id, frames done with that person), by id.
    people: tuple[tuple[int, int], ...] = ()


def stage_status(
    work: WorkDir, stage: str, selected: list[int], fresh: Freshness | None = None
) -> StageStatus:
    """Count ``stage``'s current, failed and missing results among ``selected``."""
    fresh = fresh or Freshness(work)
    wanted = set(selected)
    present = wanted & set(work.frame_indices(stage))
    done = {i for i in present if fresh.current(stage, i)}
    failed = (wanted & set(work.failed_indices(stage))) - done
    stale = len(present - done - failed)
    counts: dict[int, int] = {}
    for i in sorted(done):
        rec = work.read_frame(stage, i, ("person_ids",))
        for pid in [] if rec is None or "person_ids" not in rec else rec["person_ids"].tolist():
            counts[int(pid)] = counts.get(int(pid), 0) + 1
    missing = len(wanted) - len(done) - len(failed)
    people = tuple(sorted(counts.items()))
    return StageStatus(stage, len(done), len(failed), missing, stale, people)


def source_frames(meta: Meta) -> Callable[[int], str] | None:
    """The source's per-frame fingerprints now, or None when the source cannot be opened.

    A source that changed as a whole (another video at the same path) makes every frame
    stale: no recorded frame fingerprint can match.
    """
    try:
        src = open_source(meta.source["path"], fps=meta.fps or None, max_pixels=meta.max_pixels)
    except MonocapError:
        return None
    if src.info.fingerprint != meta.source.get("fingerprint"):
        return lambda index: "(the source changed)"

    def frame_fp(index: int) -> str:
        return src.frame_fingerprint(index) if 0 <= index < src.info.frame_count else ""

    return frame_fp


@handle_errors
def status(work_dir: WorkArg) -> None:
    """Print, per stage, how many frames are done, failed or missing.

    A result counts as done only when it is current: readable, of this schema, and made
    from the source frame and earlier results on disk now. Exits with code 12 while any
    frame of any stage present is missing (for scripts).
    """
    work = WorkDir(work_dir)
    meta = work.read_meta()
    selected = meta.selected()
    fresh = Freshness(work, source_frames(meta))
    rows = [stage_status(work, s, selected, fresh) for s in work.stages()]
    typer.echo(f"{work_dir}: {len(selected)} frames selected from {meta.source['path']}")
    typer.echo(f"{'stage':<10}{'done':>8}{'failed':>8}{'missing':>9}")
    for r in rows:
        typer.echo(f"{r.stage:<10}{r.done:>8}{r.failed:>8}{r.missing:>9}")
    if not rows:
        typer.echo("(no stage has run yet)")
    for r in rows:
        if r.people:
            listed = ", ".join(f"{pid}: {n}" for pid, n in r.people)
            typer.echo(f"{r.stage} frames per person (track: frames): {listed}")
    stale = sum(r.stale for r in rows)
    if stale:
        typer.echo(
            f"({stale} of the missing have a result file that is unreadable or out of date; "
            "rerunning the stage recomputes them)"
        )
    missing = sum(r.missing for r in rows)
    if missing:
        raise Incomplete(f"{missing} frame results missing")


def register(app: typer.Typer) -> None:
    app.command("status")(status)
