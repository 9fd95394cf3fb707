"""The one driver every stage runs under: selection, shards, resume, atomic writes, failures.

A stage is an object with a ``name`` (its folder in the work directory), a ``version``, a
``needs_frames`` flag, ``settings()`` (JSON-able, fingerprinted) and two per-frame methods,
``input_fingerprint`` and ``process``. :func:`run_stage` calls ``process`` for each selected
frame whose output is missing, stale (other inputs or settings) or of an older schema, and
writes the result atomically; so a killed run, started again, ends with the same files as an
uninterrupted one. ``process`` receives the output of the preceding frame of the same run
(``previous``; None at the first frame of a run or shard and after a failed frame), which
is what a tracker or a warm start needs; it is the same arrays whether they were just
computed or read back from disk.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from monocap.errors import FrameError, UsageError
from monocap.io.background import BackgroundWriter
from monocap.io.npz import json_field
from monocap.io.prefetch import prefetch
from monocap.io.sources import Frame, FrameSource
from monocap.io.workdir import SCHEMA_VERSION, Freshness, Meta, WorkDir, valid_frame

log = logging.getLogger(__name__)

# Failures of one frame that must not stop the others: data problems only, a FrameError
# raised on purpose (an unreadable frame, no person, unusable inputs) or a linear-algebra
# failure on the frame's numbers. Anything else (a ValueError from a shape bug, ...) is a
# bug and ends the run (the CLI: one line, or the traceback with --debug).
FRAME_FAILURES = (FrameError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class StageContext:
    """What a stage may read: the work directory, its meta and (if needed) the source."""

    work: WorkDir
    meta: Meta
    source: FrameSource | None = None
    # (stage, index) -> fingerprint of every earlier-stage result loaded since the last
    # clear: run_stage records what a frame's fingerprint read, so `status` can tell later
    # whether those inputs are still the ones the result was made from.
    reads: dict[tuple[str, int], str] = field(default_factory=dict, compare=False, repr=False)

    def load(
        self, stage: str, index: int, fields: tuple[str, ...] | None = None
    ) -> dict[str, np.ndarray] | None:
        """Another stage's result for frame ``index``: None when absent, unreadable, or out
        of date (made from results that changed since: a later stage must not build on it)."""
        data = self.work.read_frame(stage, index, fields)
        # Asked anew each time (no cache): with `run --jobs` an earlier stage may rewrite a
        # result while a later one runs.
        if data is None or not Freshness(self.work).current(stage, index):
            return None
        if "fingerprint" in data:
            self.reads[(stage, index)] = str(data["fingerprint"])
        return data


class Stage(Protocol):
    """The interface :func:`run_stage` drives (see the module docstring)."""

    name: str
    version: int
    needs_frames: bool

    def settings(self) -> dict[str, Any]: ...

    def input_fingerprint(self, ctx: StageContext, index: int) -> str: ...

    def process(
        self,
        ctx: StageContext,
        index: int,
        image: np.ndarray | None,
        previous: dict[str, np.ndarray] | None,
    ) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Shard:
    """``--shard K/N``: the K-th (1-based) of N contiguous blocks of the selected frames.

    Contiguous blocks keep trackers and warm starts useful inside each block.
    """

    k: int = 1
    n: int = 1

    @staticmethod
    def parse(text: str | None) -> Shard:
        if not text:
            return Shard()
        try:
            k, n = (int(x) for x in text.split("/"))
        except ValueError as err:
            raise UsageError(f"--shard must look like K/N (e.g. 3/10), not {text!r}") from err
        if not 1 <= k <= n:
            raise UsageError(f"--shard {text}: need 1 <= K <= N")
        return Shard(k, n)

    def take(self, indices: Sequence[int]) -> list[int]:
        m = len(indices)
        return list(indices[(self.k - 1) * m // self.n : self.k * m // self.n])


@dataclass
class StageReport:
    """What one :func:`run_stage` call did."""

    stage: str
    selected: int
    skipped: int = 0
    computed: int = 0
    failed: dict[int, str] = field(default_factory=dict)
    seconds: float = 0.0


def source_frame(stage: Stage, ctx: StageContext, index: int) -> str | None:
    """The source frame's own fingerprint when ``stage`` reads frames, else None."""
    if stage.needs_frames and ctx.source is not None:
        return ctx.source.frame_fingerprint(index)
    return None


def frame_fingerprint(
    stage: Stage, ctx: StageContext, index: int, frame_fp: str | None = None
) -> str:
    """Hash of everything frame ``index``'s output depends on (inputs, settings, versions).

    ``frame_fp`` is :func:`source_frame`'s value when the caller has it already.
    """
    extra = stage.input_fingerprint(ctx, index)
    if stage.needs_frames and ctx.source is not None:
        frame_fp = frame_fp if frame_fp is not None else source_frame(stage, ctx, index)
        extra = f"{frame_fp}|{extra}"
    blob = json.dumps(
        {
            "stage": stage.name,
            "version": stage.version,
            "schema": SCHEMA_VERSION,
            "settings": stage.settings(),
            "input": extra,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _frames(
    ctx: StageContext, stage: Stage, todo: list[int]
) -> Iterator[Frame | FrameError | None]:
    """One item per index of ``todo``, in order: the frame, its read error, or None."""
    if not stage.needs_frames:
        yield from (None for _ in todo)
    elif ctx.source is None:
        raise UsageError(f"stage {stage.name} needs the source frames")
    else:
        # Decoded in a thread, two frames ahead (bounded memory), while the stage works.
        yield from prefetch(ctx.source.iter_frames(todo), depth=2)


def _with_next(items: Iterator[Any]) -> Iterator[tuple[Any, Any]]:
    """Each item with the one after it (None after the last): the look-ahead hint."""
    it = iter(items)
    current = next(it, _NONE)
    while current is not _NONE:
        after = next(it, _NONE)
        yield current, (None if after is _NONE else after)
        current = after


_NONE = object()


def _write_and_report(
    work: WorkDir, stage: str, index: int, record: dict, settled: Callable[[int], None]
) -> None:
    work.write_frame(stage, index, record)
    settled(index)


def run_stage(
    stage: Stage,
    ctx: StageContext,
    indices: Sequence[int],
    force: bool = False,
    progress: bool = True,
    on_settled: Callable[[int], None] | None = None,
) -> StageReport:
    """Run ``stage`` over ``indices`` (already sharded), resuming; returns a report.

    ``on_settled(index)``, when given, is called once per index as soon as its outcome is
    on disk (a current result, or a failure), from the driver's or the writer's thread;
    frames already current are reported at the start. A later stage can start on them.
    """
    t0 = time.perf_counter()
    work = ctx.work
    work.stage_dir(stage.name).mkdir(parents=True, exist_ok=True)
    indices = sorted(indices)
    fingerprints: dict[int, str] = {}
    upstream: dict[int, dict[str, str]] = {}
    frame_fps = {i: source_frame(stage, ctx, i) for i in indices}
    for i in indices:
        ctx.reads.clear()
        fingerprints[i] = frame_fingerprint(stage, ctx, i, frame_fps[i])
        upstream[i] = {f"{s}/{j:06d}": fp for (s, j), fp in sorted(ctx.reads.items())}
    ctx.reads.clear()
    done = set()
    if not force:
        for i in indices:
            head = work.read_frame(stage.name, i, ("schema_version", "fingerprint"))
            if valid_frame(head, fingerprints[i]):
                done.add(i)
    todo = [i for i in indices if i not in done]
    settled = on_settled or (lambda index: None)
    for i in sorted(done):
        settled(i)
    report = StageReport(stage=stage.name, selected=len(indices), skipped=len(done))
    position = {i: p for p, i in enumerate(indices)}
    computed: dict[int, dict[str, np.ndarray]] = {}  # only the latest is kept
    bar = tqdm(
        total=len(indices),
        initial=len(done),
        desc=stage.name,
        unit="frame",
        disable=not progress,
        dynamic_ncols=True,
        leave=True,
    )
    # A stage may take a hint of the next frame (see DetectStage.look_ahead) to start on it
    # early; hints never change results.
    ahead = getattr(stage, "look_ahead", None)
    # Records are compressed and written in a thread (two at most waiting) while the next
    # frame is processed; no stage reads its own results back during a run.
    writer = BackgroundWriter(depth=2)
    frames = _frames(ctx, stage, todo)
    try:
        pairs = _with_next(zip(todo, frames, strict=True))
        for (index, item), following in pairs:
            bar.update(1)
            pos = position[index]
            if ahead is not None and following is not None:
                next_index, next_item = following
                if isinstance(next_item, Frame) and position[next_index] == pos + 1:
                    ahead(ctx, next_index, next_item.image)
            previous = None
            if pos > 0:
                prev_index = indices[pos - 1]
                previous = computed.get(prev_index)
                if previous is None and prev_index in done:
                    previous = work.read_frame(stage.name, prev_index)
            computed.clear()
            try:
                if isinstance(item, FrameError):
                    raise item
                image = item.image if isinstance(item, Frame) else None
                out = stage.process(ctx, index, image, previous)
            except FRAME_FAILURES as err:
                message = str(err)
                if not isinstance(err, FrameError):
                    message = f"{type(err).__name__}: {message}"
                log.warning("%s: frame %d failed: %s", stage.name, index, message)
                # The old result goes first: from now on nothing may read it as current.
                work.discard_frame(stage.name, index)
                work.write_failure(stage.name, index, message)
                settled(index)
                report.failed[index] = message
                continue
            rate = ctx.meta.fps
            record = {
                **out,
                "schema_version": SCHEMA_VERSION,
                "fingerprint": fingerprints[index],
                "frame_index": index,
                "frame_time": index / rate if rate > 0 else float("nan"),
                "stage": stage.name,
                # What `status` checks without the stage's settings (see io/workdir.py).
                "upstream": json_field(upstream[index]),
            }
            if isinstance(item, Frame):
                record["frame_name"] = item.name
            if frame_fps[index] is not None:
                record["source_frame"] = frame_fps[index]
            writer.submit(_write_and_report, work, stage.name, index, record, settled)
            computed[index] = {k: np.asarray(v) for k, v in record.items()}
            report.computed += 1
    finally:
        frames.close()  # stops the decoding thread at once, whatever ended the loop
        writer.close()
        bar.close()
        report.seconds = time.perf_counter() - t0
    work.record_failures(stage.name)
    return report


def format_ranges(indices: Iterable[int]) -> str:
    """Integers as ascending ``"a-b, c"`` runs (consecutive values merged), e.g. frame indices."""
    out: list[str] = []
    idx = sorted(indices)
    i = 0
    while i < len(idx):
        j = i
        while j + 1 < len(idx) and idx[j + 1] == idx[j] + 1:
            j += 1
        out.append(str(idx[i]) if i == j else f"{idx[i]}-{idx[j]}")
        i = j + 1
    return ", ".join(out)
