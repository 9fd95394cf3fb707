"""``run(..., jobs=N)``: refine in worker processes while fit goes on.

Detect already keeps two cores busy on its own (the next frame's body search beside this
frame's hands and face). Fit is one chain (each frame starts from the previous frame's
result), so it runs here, in order, exactly as in a sequential run. Refine solves chunk
``c`` from the fit of its window only (its frames and ``overlap`` frames of context on each
side, see :mod:`monocap.refine.stage`), and any chunk alone writes the bytes of one
uninterrupted run. Each worker process keeps one refine stage for the whole run
(:class:`monocap.pipeline.refine.RefineSession`) and owns chunks, lowest first: as fit
settles a frame, the worker that owns a window holding it computes that frame's inputs,
view, flow and linearisation (``RefineStage.prepare``, two thirds of refine's time), and
it solves the chunk once fit has settled the whole window. A frame shared by two windows of
one worker is prepared once. While fit runs, ``jobs - 1`` workers are busy; once fit is
inside the last window and afterwards ``jobs``, each taking the lowest chunk nobody owns,
but not the one right after another worker's last chunk while that worker owns nothing
else: it holds the ``2 x overlap`` frames the two windows share (:meth:`_claimable`).
Memory stays bounded: a worker owns at most two unsolved chunks, so it holds at most two
windows of prepared frames.
"""

from __future__ import annotations

import logging
import multiprocessing
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path

from monocap.pipeline.context import context_for_work
from monocap.pipeline.fit import FitOptions, fit
from monocap.pipeline.refine import RefineOptions, RefineSession, refine
from monocap.pipeline.summary import StageSummary
from monocap.stage import FRAME_FAILURES

log = logging.getLogger(__name__)


def warm_up(options: RefineOptions) -> None:
    """What every refine chunk of a worker needs first, done once while fit estimates the
    shape (the second core has nothing else to do then): the imports, and the surface
    vertices the texture term samples (remembered, :func:`monocap.refine.stage.spread_vertices`).
    Without it the second worker paid its start-up when fit ended, on the run's last
    stretch, where it waits on the final chunks."""
    from monocap.body import BodyParams, load_body_model, rest_vertices
    from monocap.refine.stage import spread_vertices

    model = load_body_model(options.model, options.model_dir)
    spread_vertices(rest_vertices(model, BodyParams.zeros(model).phi), options.vertices)


# In a worker process: the refine session of this run (work directory and options), kept
# from task to task so that one chunk's prepared frames serve the next.
_SESSION: dict[tuple[str, RefineOptions], RefineSession] = {}


def _session(work: str, options: RefineOptions) -> RefineSession:
    key = (work, options)
    if key not in _SESSION:
        _SESSION.clear()
        _SESSION[key] = RefineSession(work, options)
    return _SESSION[key]


@dataclass(frozen=True)
class TaskResult:
    """What a worker's task hands back: the CPU seconds it took in the worker (all its
    threads, ``time.process_time``) and, for a solved chunk, refine's summary of it."""

    cpu: float
    summary: StageSummary | None = None


def prepare_frames(work: str, options: RefineOptions, indices: list[int]) -> TaskResult:
    """Compute ahead what this worker's chunks need of these settled frames."""
    c0 = time.process_time()
    try:
        _session(work, options).prepare(indices)
    except FRAME_FAILURES as err:
        # The chunk meets the same failure again, and records it on its frame.
        log.debug("refine: preparing frames %s failed: %s", indices, err)
    return TaskResult(time.process_time() - c0)


def refine_chunk(
    work: str, options: RefineOptions, chunk: int, n_chunks: int, force: bool
) -> TaskResult:
    """Refine chunk ``chunk`` (0-based) of ``n_chunks``: the shard that holds exactly it,
    with this worker's session (what earlier tasks prepared)."""
    c0 = time.process_time()
    shard = f"{chunk + 1}/{n_chunks}"
    summary = refine(work, options, shard=shard, force=force, session=_session(work, options))
    return TaskResult(time.process_time() - c0, summary)


# Frames per prepare task: small enough that a worker soon turns to a window that fit
# has just completed, large enough that handing out tasks costs nothing.
PREPARE_BATCH = 4
# Unsolved chunks a worker may own at once (the memory bound of the module docstring).
OWNED_AT_MOST = 2


@dataclass(frozen=True)
class Span:
    """One task of a worker, timed in the scheduling process (``time.perf_counter``, s):
    ``kind`` ``"prepare"`` (``frames``: their indices) or ``"solve"`` (``frames``: the chunk,
    0-based); ``cpu``: the seconds it took in the worker (NaN when it failed)."""

    worker: int
    kind: str
    frames: tuple[int, ...]
    start: float
    end: float
    cpu: float


@dataclass
class Timeline:
    """What the scheduler of a run records, ``time.perf_counter`` seconds: when fit settled
    each frame (index, time) and every finished worker task (bench/timeline.py reads it)."""

    settled: list[tuple[int, float]] = field(default_factory=list)
    spans: list[Span] = field(default_factory=list)


@dataclass
class _Worker:
    """One worker process (a pool of one, so tasks reach the process that prepared)."""

    pool: ProcessPoolExecutor
    busy: bool = False
    started: float = 0.0  # when the running task was handed out (perf_counter)
    chunks: list[int] = field(default_factory=list)  # owned, not yet handed out to solve
    prepared: set[int] = field(default_factory=set)  # positions handed out to prepare
    last: int | None = None  # the highest chunk it has owned: it holds its frames


class _Scheduler:
    """Hands refine work to the workers as fit settles frames (thread-safe)."""

    def __init__(
        self,
        workers: list[_Worker],
        work: Path,
        options: RefineOptions,
        selected: list[int],
        force: bool,
        timeline: Timeline | None = None,
    ) -> None:
        from monocap.refine.stage import Chunking

        self.workers, self.work, self.options, self.force = workers, work, options, force
        self.chunking = Chunking(options.chunk, options.overlap)
        self.n = len(selected)
        self.n_chunks = -(-self.n // options.chunk)
        # Positions [0, need[c]) of the selection must be settled before chunk c can start.
        self.need = [self.chunking.window(c, self.n)[1] for c in range(self.n_chunks)]
        self.position = {i: p for p, i in enumerate(selected)}
        self.selected = selected
        self.settled: set[int] = set()
        self.prefix = 0  # positions [0, prefix) are settled
        self.owned: set[int] = set()  # chunks that have (or had) an owner
        self.lowest = 0  # every chunk below it has an owner
        self.solving = 0  # chunks handed out to solve
        self.limit = max(len(workers) - 1, 1)
        self.fit_over = False
        self.stopped = False
        self.any_result = False
        self.futures: list[Future] = []
        self.summaries: list[Future] = []
        self.timeline = timeline if timeline is not None else Timeline()
        # Re-entrant: a future already done when its callback is added runs it right here.
        self.lock = threading.RLock()

    def frame_settled(self, index: int) -> None:
        with self.lock:
            self.timeline.settled.append((index, time.perf_counter()))
            self.settled.add(self.position[index])
            while self.prefix in self.settled:
                self.prefix += 1
            if self.n - self.prefix <= self.chunking.size + self.chunking.overlap:
                # Fit is inside the last window: every worker may start, so that the last
                # chunks are prepared as they settle instead of all at the end (one worker
                # from scratch on the last window was the run's tail).
                self.limit = len(self.workers)
            self._pump()

    def fit_finished(self, start_refine: bool) -> None:
        with self.lock:
            self.fit_over = True
            self.limit = len(self.workers)
            if not start_refine:
                self.stopped = True  # nothing more to hand out
            self._pump()

    def _finished(self, worker: _Worker, task: tuple, future: Future) -> None:
        with self.lock:
            worker.busy = False
            kind, what = ("solve", (task[3],)) if task[0] is refine_chunk else ("prepare", task[3])
            w = self.workers.index(worker)
            failed = future.exception() is not None
            cpu = float("nan") if failed else future.result().cpu
            span = Span(w, kind, tuple(what), worker.started, time.perf_counter(), cpu)
            self.timeline.spans.append(span)
            if failed:
                self.stopped = True  # wait_all raises it
            self._pump()

    def _ready(self, chunk: int) -> bool:
        return self.fit_over or self.prefix >= self.need[chunk]

    def _started(self) -> bool:
        # Refine refuses a work directory without any fit result: wait for the first one.
        if not self.any_result:
            frames = self.selected[: self.n if self.fit_over else self.prefix]
            self.any_result = any((self.work / "fit" / f"{i:06d}.npz").is_file() for i in frames)
        return self.any_result

    def _needs_prepare(self, chunk: int) -> bool:
        """Whether chunk ``chunk`` will compute anything (a resumed run skips its frames):
        some frame of it has no refine result yet (or ``force``)."""
        first, last = chunk * self.chunking.size, min((chunk + 1) * self.chunking.size, self.n)
        refine_dir = self.work / "refine"
        return self.force or not all(
            (refine_dir / f"{self.selected[p]:06d}.npz").is_file() for p in range(first, last)
        )

    def _task(self, w: _Worker) -> tuple | None:
        """The next task for free worker ``w``: solve its lowest chunk once its window is
        settled, else prepare settled frames of its chunks, else own the next chunk."""
        while True:
            if w.chunks and self._ready(w.chunks[0]):
                chunk = w.chunks.pop(0)
                self.solving += 1
                args = (str(self.work), self.options, chunk, self.n_chunks, self.force)
                return (refine_chunk, *args)
            for chunk in w.chunks:
                if not self._needs_prepare(chunk):
                    continue
                lo, hi = self.chunking.window(chunk, self.n)
                todo = [p for p in range(lo, min(hi, self.prefix)) if p not in w.prepared]
                if todo:
                    todo = todo[:PREPARE_BATCH]
                    w.prepared.update(todo)
                    frames = [self.selected[p] for p in todo]
                    return (prepare_frames, str(self.work), self.options, frames)
            chunk = self._claimable(w)
            if chunk is None:
                return None
            self.owned.add(chunk)
            w.chunks.append(chunk)
            w.last = chunk if w.last is None else max(w.last, chunk)

    def _claimable(self, w: _Worker) -> int | None:
        """The chunk free worker ``w`` should own next, if any: the lowest without an owner
        whose window fit has begun to settle, but not the one right after the last chunk of
        another worker that owns nothing else yet: that worker holds the frames the two
        windows share and takes it next (a chunk next to another worker's costs
        ``2 x overlap`` frames prepared twice). Then ``w`` takes the next one, or, when
        there is none yet, waits if it owns chunks and takes that one if it owns none."""
        if len(w.chunks) >= OWNED_AT_MOST:
            return None
        while self.lowest in self.owned:
            self.lowest += 1
        unowned = (c for c in range(self.lowest, self.n_chunks) if c not in self.owned)
        chunk = next(unowned, None)
        while chunk is not None and self._begun(chunk):
            left = any(x is not w and x.last == chunk - 1 and not x.chunks for x in self.workers)
            later = next(unowned, None)
            if not left:
                return chunk
            if later is None or not self._begun(later):
                # Nothing else to take: wait when it has chunks of its own, else take it.
                return None if w.chunks else chunk
            chunk = later  # left to the worker that holds its first frames
        return None

    def _begun(self, chunk: int) -> bool:
        """Whether fit has settled some frame of chunk ``chunk``'s window (or is over)."""
        return self.fit_over or self.prefix > self.chunking.window(chunk, self.n)[0]

    def _pump(self) -> None:
        if self.stopped or not self._started():
            return
        for w in self.workers:
            if sum(x.busy for x in self.workers) >= self.limit:
                return
            if w.busy:
                continue
            task = self._task(w)
            if task is None:
                continue
            w.busy, w.started = True, time.perf_counter()
            future = w.pool.submit(*task)
            self.futures.append(future)
            if task[0] is refine_chunk:
                self.summaries.append(future)
            future.add_done_callback(lambda f, w=w, task=task: self._finished(w, task, f))

    def wait_all(self) -> list[StageSummary]:
        """Block until every chunk has been solved; their summaries (raises the first
        failure)."""
        while True:
            with self.lock:
                for f in self.futures:
                    if f.done() and f.exception() is not None:
                        raise f.exception()
                pending = [f for f in self.futures if not f.done()]
                over = self.stopped or self.solving >= self.n_chunks
                if over and not pending:
                    return [f.result().summary for f in self.summaries]
            wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)


def merged(parts: list[StageSummary], directory: Path) -> StageSummary | None:
    """One refine summary from its chunks' summaries (seconds: the workers' sum)."""
    if not parts:
        return None
    failed: dict[int, str] = {}
    for p in parts:
        failed.update(p.failed)
    return replace(
        parts[0],
        directory=directory,
        selected=sum(p.selected for p in parts),
        computed=sum(p.computed for p in parts),
        skipped=sum(p.skipped for p in parts),
        failed=failed,
        seconds=sum(p.seconds for p in parts),
    )


def fit_and_refine(
    work: str | Path,
    fit_options: FitOptions | None,
    refine_options: RefineOptions | None,
    jobs: int,
    force: bool = False,
    progress: bool = False,
    timeline: Timeline | None = None,
) -> tuple[StageSummary, StageSummary | None]:
    """Fit here and refine in ``jobs`` worker processes, overlapping (module docstring).

    Same files as ``fit(...)`` then ``refine(...)``. Returns both summaries; refine's is
    None when fit failed on every frame (nothing to refine). ``timeline``, when given,
    receives when each frame settled and each worker task ran.
    """
    work = Path(work)
    options = refine_options or RefineOptions()
    selected = context_for_work(work).meta.selected()
    # spawn: the workers must not inherit this process's onnxruntime and OpenCV threads.
    context = multiprocessing.get_context("spawn")
    with ExitStack() as stack:
        workers = [
            _Worker(stack.enter_context(ProcessPoolExecutor(max_workers=1, mp_context=context)))
            for _ in range(jobs)
        ]
        warming = [w.pool.submit(warm_up, options) for w in workers]
        sched = _Scheduler(workers, work, options, selected, force, timeline)
        try:
            fit_summary = fit(
                work, fit_options, force=force, progress=progress, on_settled=sched.frame_settled
            )
        except BaseException:
            sched.fit_finished(start_refine=False)
            raise
        sched.fit_finished(start_refine=not fit_summary.all_failed)
        parts = sched.wait_all()
        for future in warming:
            future.result()  # a worker that could not start says why
    return fit_summary, merged(parts, work / "refine")
