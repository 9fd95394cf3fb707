"""A model of `monocap run --jobs`'s fit and refine on idle cores, whatever the machine's load.

The scheduler is the real one (:class:`monocap.pipeline.parallel._Scheduler`); its workers
and fit are simulated processes whose tasks take given CPU seconds (:class:`Costs`): fit
one frame after another, a worker's prepare of a frame it does not hold yet, and a chunk's
solve (per window frame, plus a prepare for each window frame the worker does not hold:
the solve computes those itself). A worker holds what it prepared or solved until a solve
drops the frames before its window, as :class:`monocap.refine.stage.RefineStage` does.
Runnable processes share the cores equally (processor sharing, each at most one core):
the wall time of a schedule on ``cores`` idle cores, from fit's first frame to the last
chunk. It leaves out start-up, detect, fit's shape pass, memory and caches: it compares
schedules, it does not replace timing one.

bench/timeline.py runs it with the costs it measured on the real clip.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

from monocap.pipeline import parallel
from monocap.pipeline.refine import RefineOptions
from monocap.refine.stage import Chunking


@dataclass(frozen=True)
class Costs:
    """CPU seconds: ``fit`` per frame, ``prepare`` per frame a worker prepares (inputs,
    view, flow, linearisation), ``solve`` per window frame of a chunk's solve."""

    fit: float
    prepare: float
    solve: float


@dataclass(frozen=True)
class Simulated:
    """A modelled run: ``seconds`` from fit's first frame to the last chunk solved,
    ``fit_seconds`` to fit's last frame, ``computed_twice`` frame preparations beyond one
    per frame (a frame two workers prepared counts once more), ``chunks`` each worker's
    solved chunks in order."""

    seconds: float
    fit_seconds: float
    computed_twice: int
    chunks: tuple[tuple[int, ...], ...]


@dataclass
class _Task:
    left: float  # CPU seconds still to run
    future: Future


@dataclass
class _Pool:
    """A simulated worker process: ``submit`` prices the task from what it holds."""

    costs: Costs
    chunking: Chunking
    n: int
    held: set[int] = field(default_factory=set)  # selected positions
    computed: int = 0  # frames it prepared (ahead or in a solve)
    task: _Task | None = None

    def submit(self, fn, *args) -> Future:
        future: Future = Future()
        if fn is parallel.prepare_frames:
            new = set(args[2]) - self.held  # (positions are indices here)
            self.held |= new
            cost = self.costs.prepare * len(new)
        else:
            lo, hi = self.chunking.window(args[2], self.n)
            new = set(range(lo, hi)) - self.held
            self.held = {p for p in self.held | set(range(lo, hi)) if p >= lo}
            cost = self.costs.prepare * len(new) + self.costs.solve * (hi - lo)
        self.computed += len(new)
        self.task = _Task(cost, future)
        return future


def simulate(
    n_frames: int,
    costs: Costs,
    jobs: int = 2,
    cores: int = 2,
    options: RefineOptions | None = None,
) -> Simulated:
    """The modelled run of fit and ``jobs`` refine workers over ``n_frames`` frames (module
    docstring); exact event by event."""
    options = options or RefineOptions()
    chunking = Chunking(options.chunk, options.overlap)
    pools = [_Pool(costs, chunking, n_frames) for _ in range(jobs)]
    frames = list(range(n_frames))
    sched = parallel._Scheduler(
        [parallel._Worker(p) for p in pools], Path("."), options, frames, force=True
    )
    sched.any_result = True  # (no work directory: fit's results are taken as written)
    t, settled, fit_left, fit_end = 0.0, 0, costs.fit, 0.0
    while True:
        running = [p for p in pools if p.task is not None]
        fitting = settled < n_frames
        n_run = len(running) + fitting
        if n_run == 0:
            break
        rate = min(1.0, cores / n_run)
        step = min([fit_left] * fitting + [p.task.left for p in running]) / rate
        t += step
        done = []
        for p in running:
            p.task.left -= step * rate
            if p.task.left <= 1e-12:
                done.append(p)
        if fitting:
            fit_left -= step * rate
            if fit_left <= 1e-12:
                sched.frame_settled(settled)
                settled += 1
                fit_left = costs.fit
                if settled == n_frames:
                    fit_end = t
                    sched.fit_finished(start_refine=True)
        for p in done:
            future, p.task = p.task.future, None
            future.set_result(parallel.TaskResult(0.0))  # the scheduler hands out the next
    per_worker = tuple(
        tuple(s.frames[0] for s in sched.timeline.spans if s.worker == w and s.kind == "solve")
        for w in range(jobs)
    )
    twice = sum(p.computed for p in pools) - n_frames
    return Simulated(t, fit_end, twice, per_worker)


def costs_from(
    spans: Sequence[parallel.Span],
    windows: dict[int, tuple[int, int]],
    position: dict[int, int],
    fit_per_frame: float,
) -> Costs:
    """The costs of a measured run: each prepare task's CPU over its frames; each solve's
    CPU less a prepare for each of its window's frames its worker did not hold, over the
    window's frames (``windows``: chunk -> [lo, hi) positions; ``position``: frame index
    -> position)."""
    prepares = [s for s in spans if s.kind == "prepare"]
    n_prepared = sum(len(s.frames) for s in prepares)
    prepare = sum(s.cpu for s in prepares) / max(n_prepared, 1)
    held: dict[int, set[int]] = {}
    solve_cpu, window_frames = 0.0, 0
    for s in sorted(spans, key=lambda s: s.start):
        mine = held.setdefault(s.worker, set())
        if s.kind == "prepare":
            mine.update(position[i] for i in s.frames)
            continue
        lo, hi = windows[s.frames[0]]
        solve_cpu += s.cpu - prepare * len(set(range(lo, hi)) - mine)
        window_frames += hi - lo
        held[s.worker] = {p for p in mine | set(range(lo, hi)) if p >= lo}
    return Costs(fit_per_frame, prepare, max(solve_cpu, 0.0) / max(window_frames, 1))
