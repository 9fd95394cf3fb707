"""``run(..., jobs=N)``: refine windows solved in worker processes while fit goes on.

Detect already keeps two cores busy on its own (the next frame's body search beside this
frame's hands and face). Fit is one chain (each frame starts from the previous frame's
result), so it runs here, in order, exactly as in a sequential run. Refine solves chunk
``c`` from the fit of its window only (its frames and ``overlap`` frames of context on each
side, see :mod:`monocap.refine.stage`), and any chunk alone writes the bytes of one
uninterrupted run; so each chunk goes to a worker process as soon as fit has settled every
frame of its window. While fit runs, ``jobs - 1`` workers refine; afterwards ``jobs``.
Memory stays bounded: a worker holds one window's images, and the chunks waiting for a
worker are only numbers.
"""

from __future__ import annotations

import multiprocessing
import threading
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import replace
from pathlib import Path

from monocap.pipeline.context import context_for_work
from monocap.pipeline.fit import FitOptions, fit
from monocap.pipeline.refine import RefineOptions, refine
from monocap.pipeline.summary import StageSummary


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


def refine_chunk(
    work: str, options: RefineOptions, chunk: int, n_chunks: int, force: bool
) -> StageSummary:
    """Refine chunk ``chunk`` (0-based) of ``n_chunks``: the shard that holds exactly it."""
    return refine(work, options, shard=f"{chunk + 1}/{n_chunks}", force=force)


class _Scheduler:
    """Hands refine chunks to the pool as fit settles their windows (thread-safe)."""

    def __init__(
        self,
        pool: ProcessPoolExecutor,
        work: Path,
        options: RefineOptions,
        selected: list[int],
        jobs: int,
        force: bool,
    ) -> None:
        from monocap.refine.stage import Chunking

        self.pool, self.work, self.options, self.force = pool, work, options, force
        chunking = Chunking(options.chunk, options.overlap)
        self.n_chunks = -(-len(selected) // options.chunk)
        # Positions [0, need[c]) of the selection must be settled before chunk c can start.
        self.need = [chunking.window(c, len(selected))[1] for c in range(self.n_chunks)]
        self.position = {i: p for p, i in enumerate(selected)}
        self.selected = selected
        self.settled: set[int] = set()
        self.prefix = 0  # positions [0, prefix) are settled
        self.next = 0  # the next chunk to hand out
        self.limit = max(jobs - 1, 1)
        self.jobs = jobs
        self.running: set[Future] = set()
        self.done: list[Future] = []
        self.fit_over = False
        self.any_result = False
        # Re-entrant: a future already done when its callback is added runs it right here.
        self.lock = threading.RLock()

    def frame_settled(self, index: int) -> None:
        with self.lock:
            self.settled.add(self.position[index])
            while self.prefix in self.settled:
                self.prefix += 1
            self._pump()

    def fit_finished(self, start_refine: bool) -> None:
        with self.lock:
            self.fit_over = True
            self.limit = self.jobs
            if not start_refine:
                self.next = self.n_chunks  # nothing more to hand out
            self._pump()

    def _finished(self, future: Future) -> None:
        with self.lock:
            self.running.discard(future)
            self.done.append(future)
            self._pump()

    def _ready(self, chunk: int) -> bool:
        if self.fit_over:
            return True
        if self.prefix < self.need[chunk]:
            return False
        # Refine refuses a work directory without any fit result: wait for the first one.
        if not self.any_result:
            frames = self.selected[: self.prefix]
            self.any_result = any(self.work_has_fit(i) for i in frames)
        return self.any_result

    def work_has_fit(self, index: int) -> bool:
        return (self.work / "fit" / f"{index:06d}.npz").is_file()

    def _pump(self) -> None:
        while self.next < self.n_chunks and len(self.running) < self.limit:
            if not self._ready(self.next):
                return
            future = self.pool.submit(
                refine_chunk, str(self.work), self.options, self.next, self.n_chunks, self.force
            )
            self.next += 1
            self.running.add(future)
            future.add_done_callback(self._finished)

    def wait_all(self) -> list[StageSummary]:
        """Block until every chunk handed out has finished; their summaries (raises the
        first failure)."""
        while True:
            with self.lock:
                running = set(self.running)
                if not running and self.next >= self.n_chunks:
                    return [f.result() for f in self.done]
            wait(running, timeout=1.0, return_when=FIRST_COMPLETED)
            with self.lock:
                for f in self.done:
                    if f.exception() is not None:
                        raise f.exception()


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
) -> tuple[StageSummary, StageSummary | None]:
    """Fit here and refine in ``jobs`` worker processes, overlapping (module docstring).

    Same files as ``fit(...)`` then ``refine(...)``. Returns both summaries; refine's is
    None when fit failed on every frame (nothing to refine).
    """
    work = Path(work)
    options = refine_options or RefineOptions()
    selected = context_for_work(work).meta.selected()
    # spawn: the workers must not inherit this process's onnxruntime and OpenCV threads.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        # One task each: the pool starts a worker per task waiting (results never change).
        warming = [pool.submit(warm_up, options) for _ in range(jobs)]
        sched = _Scheduler(pool, work, options, selected, jobs, force)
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
