"""Where the two cores of `monocap run --jobs 2` go, on the real clip of bench/real.py.

The run is the one `monocap run --jobs 2` makes (detect, then fit here with refine in two
worker processes, :mod:`monocap.pipeline.parallel`), called in this process so that its
phases can be timed from inside: detect; fit's start (body model, shape pass) up to its
first settled frame; fit's frames; and the tail, from fit's last frame to the last refine
chunk. A thread samples the CPU time of this process and of its worker processes
(``/proc``) every 50 ms; per phase the table gives how many cores each kept busy (CPU
seconds / wall seconds). The workers' tasks are the scheduler's own record
(:class:`monocap.pipeline.parallel.Timeline`: wall time in this process, CPU time in the
worker), so the worker table holds on a loaded machine too: its CPU seconds are the work,
its idle seconds what the schedule left. Start-up costs are separate processes or calls,
timed alone: the CLI's imports, opening detect's networks, a worker's spawn and warm-up,
a refine session.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from bench.real import find_clip
from bench.schedule import costs_from, simulate
from monocap.pipeline.parallel import Span

JOBS = 2
SAMPLE_S = 0.05
_TICK = os.sysconf("SC_CLK_TCK")


def _cpu_seconds(pid: int) -> float:
    """utime + stime of process ``pid`` (all its threads), seconds; 0 once it has gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / _TICK


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


@dataclass
class Sampler:
    """CPU seconds of this process and of its children, sampled in a thread: ``samples``
    (perf_counter s, this process's CPU s, the children's CPU s)."""

    samples: list[tuple[float, float, float]] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _last: dict[int, float] = field(default_factory=dict)  # child pid -> its last CPU s

    def _sample(self) -> None:
        me = os.getpid()
        for pid in _children(me):
            self._last[pid] = max(self._last.get(pid, 0.0), _cpu_seconds(pid))
        # A child that has gone keeps its last reading (its CPU time stays counted).
        self.samples.append((time.perf_counter(), _cpu_seconds(me), sum(self._last.values())))

    def _loop(self) -> None:
        while not self._stop.wait(SAMPLE_S):
            self._sample()

    def __enter__(self) -> Sampler:
        self._sample()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self._sample()

    def between(self, t0: float, t1: float) -> tuple[float, float]:
        """CPU seconds of (this process, the children) from ``t0`` to ``t1``: the samples
        nearest each end."""

        def at(t: float) -> tuple[float, float]:
            s = min(self.samples, key=lambda x: abs(x[0] - t))
            return s[1], s[2]

        a, b = at(t0), at(t1)
        return b[0] - a[0], b[1] - a[1]


def busy_seconds(spans: Sequence[Span], worker: int, t0: float, t1: float) -> float:
    """Wall seconds within [``t0``, ``t1``] in which ``worker`` ran a task."""
    return sum(max(0.0, min(s.end, t1) - max(s.start, t0)) for s in spans if s.worker == worker)


def computed_frames(
    spans: Sequence[Span], windows: dict[int, tuple[int, int]], position: dict[int, int]
) -> dict[int, set[int]]:
    """Per worker, the selected positions whose refine inputs it computed: the frames it
    prepared and those of the windows it solved (``windows``: chunk -> [lo, hi) positions;
    ``position``: frame index -> position in the selection)."""
    out: dict[int, set[int]] = {}
    for s in spans:
        held = out.setdefault(s.worker, set())
        if s.kind == "solve":
            held.update(range(*windows[s.frames[0]]))
        else:
            held.update(position[i] for i in s.frames)
    return out


def computed_twice(held: dict[int, set[int]]) -> int:
    """How many positions more than one worker computed (each one frame's inputs twice)."""
    seen: dict[int, int] = {}
    for frames in held.values():
        for p in frames:
            seen[p] = seen.get(p, 0) + 1
    return sum(n > 1 for n in seen.values())


def _startup_lines(work: Path) -> list[str]:
    """The start-up costs, each timed alone (wall s)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from monocap.detect.networks import DefaultNetworks
    from monocap.pipeline import parallel
    from monocap.pipeline.refine import RefineOptions, RefineSession

    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import monocap.cli.app"], check=True)
    imports = time.perf_counter() - t0
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    bare = time.perf_counter() - t0
    t0 = time.perf_counter()
    DefaultNetworks.open(None)
    nets = time.perf_counter() - t0
    context = multiprocessing.get_context("spawn")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        pool.submit(parallel.warm_up, RefineOptions()).result()
        spawn = time.perf_counter() - t0
    t0 = time.perf_counter()
    session = RefineSession(work, RefineOptions())
    session.prepare(session.ctx.meta.selected()[:1])
    first = time.perf_counter() - t0
    return [
        "| start-up cost (alone) | wall s |",
        "|---|---:|",
        f"| Python itself (`python -c pass`) | {bare:.2f} |",
        f"| `import monocap.cli.app` (Python included) | {imports:.2f} |",
        f"| detect's networks (`DefaultNetworks.open`, 7 onnxruntime sessions) | {nets:.2f} |",
        f"| a refine worker: spawn and warm-up | {spawn:.2f} |",
        f"| a refine session and its first prepared frame (segmenter included) | {first:.2f} |",
    ]


def run() -> list[str]:
    clip = find_clip()
    if clip is None:
        return [
            "## run --jobs 2: where the cores go",
            "",
            "Not measured: the real clip is not here.",
        ]
    from monocap import pipeline
    from monocap.pipeline import parallel
    from monocap.pipeline.context import context_for_work
    from monocap.pipeline.refine import RefineOptions
    from monocap.refine.stage import Chunking

    timeline = parallel.Timeline()
    options = RefineOptions()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / "run"
        load = os.getloadavg()[0]
        with Sampler() as cpu:
            t0 = time.perf_counter()
            pipeline.detect(clip, work)
            t_detect = time.perf_counter()
            parallel.fit_and_refine(work, None, options, JOBS, timeline=timeline)
            t_end = time.perf_counter()
        selected = context_for_work(work).meta.selected()
        startup = _startup_lines(work)
    settled = sorted(t for _, t in timeline.settled)
    spans = timeline.spans
    fit_end = settled[-1]
    last_task = max([fit_end, *(s.end for s in spans)])
    phases = [
        ("detect", t0, t_detect),
        ("fit: model, shape pass, first frame", t_detect, settled[0]),
        ("fit: the frames (refine beside it)", settled[0], fit_end),
        ("tail: refine after fit's last frame", fit_end, last_task),
        ("the workers' shutdown, after their last task", last_task, t_end),
        ("whole run (in-process: no start-up)", t0, t_end),
    ]
    lines = [
        f"## run --jobs {JOBS}: where the cores go ({len(selected)} frames, real 1080p clip)",
        "",
        f"`monocap run --jobs {JOBS}`'s stages on {clip.parent.name}/{clip.name}, called in "
        f"one process (bench/timeline.py; load average {load:.1f} at its start); CPU time "
        f"sampled every 50 ms. Cores busy = CPU seconds / wall seconds ({os.cpu_count()} "
        "cores).",
        "",
        "| phase | wall s | cores busy: main process | cores busy: refine workers |",
        "|---|---:|---:|---:|",
    ]
    for name, a, b in phases:
        main, kids = cpu.between(a, b)
        wall = max(b - a, 1e-9)
        lines.append(f"| {name} | {wall:.2f} | {main / wall:.2f} | {kids / wall:.2f} |")
    chunking = Chunking(options.chunk, options.overlap)
    n_chunks = -(-len(selected) // options.chunk)
    windows = {c: chunking.window(c, len(selected)) for c in range(n_chunks)}
    held = computed_frames(spans, windows, {i: p for p, i in enumerate(selected)})
    n_fit = max(len(settled) - 1, 1)  # frames fit settled after its first
    lines += [
        "",
        "Each worker's tasks (CPU: in the worker; idle: wall seconds without a task while "
        "fit settled frames, and after fit's last frame until the workers' last task ended):",
        "",
        "| worker | prepare tasks | their CPU s | chunks solved | their CPU s "
        "| idle beside fit s | idle in the tail s |",
        "|---|---:|---:|---|---:|---:|---:|",
    ]
    for w in range(JOBS):
        mine = [s for s in spans if s.worker == w]
        prep = [s for s in mine if s.kind == "prepare"]
        solve = sorted((s for s in mine if s.kind == "solve"), key=lambda s: s.start)
        beside = (fit_end - settled[0]) - busy_seconds(spans, w, settled[0], fit_end)
        tail = (last_task - fit_end) - busy_seconds(spans, w, fit_end, last_task)
        lines.append(
            f"| {w} | {len(prep)} | {sum(s.cpu for s in prep):.2f} | "
            f"{', '.join(str(s.frames[0]) for s in solve) or '-'} | "
            f"{sum(s.cpu for s in solve):.2f} | {beside:.2f} | {tail:.2f} |"
        )
    lines += [
        "",
        f"Frames whose refine inputs two workers computed (shared by the windows of chunks "
        f"solved by different workers): {computed_twice(held)} of {len(selected)}. Chunk "
        f"solves after fit's last frame: "
        + (
            ", ".join(
                f"{s.frames[0]} (worker {s.worker}, {s.end - max(s.start, fit_end):.2f} s "
                "of it after fit)"
                for s in sorted(spans, key=lambda s: s.start)
                if s.kind == "solve" and s.end > fit_end
            )
            or "none"
        )
        + ".",
        "",
        *model_lines(spans, windows, selected, cpu.between(settled[0], fit_end)[0] / n_fit),
        "",
        *startup,
    ]
    return lines


MODEL_LENGTHS = (100, 300, 1000)  # frames of the modelled clips


def model_lines(
    spans: Sequence[Span],
    windows: dict[int, tuple[int, int]],
    selected: list[int],
    fit_per_frame: float,
) -> list[str]:
    """The schedule modelled on 2 idle cores (bench/schedule.py) with this run's costs."""
    from monocap.pipeline.refine import RefineOptions
    from monocap.refine.stage import Chunking

    costs = costs_from(spans, windows, {i: p for p, i in enumerate(selected)}, fit_per_frame)
    o = RefineOptions()
    chunking = Chunking(o.chunk, o.overlap)
    lines = [
        f"The same scheduler modelled on {JOBS} idle cores (bench/schedule.py: simulated "
        "fit and workers whose tasks take this run's CPU costs, fit "
        f"{1000 * costs.fit:.1f} ms per frame, a worker's prepare {1000 * costs.prepare:.1f} "
        f"ms per frame, a solve {1000 * costs.solve:.1f} ms per window frame; from fit's "
        "first frame to the last chunk, start-up, detect and the shape pass left out; bound: "
        f"all its CPU work over {JOBS} cores):",
        "",
        "| frames | modelled s | ms per frame | fit's last frame s | frames prepared twice "
        "| bound s |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for n in MODEL_LENGTHS:
        sim = simulate(n, costs, jobs=JOBS, cores=JOBS, options=o)
        n_chunks = -(-n // chunking.size)
        frames = sum(hi - lo for lo, hi in (chunking.window(c, n) for c in range(n_chunks)))
        work = n * costs.fit + (n + sim.computed_twice) * costs.prepare + frames * costs.solve
        lines.append(
            f"| {n} | {sim.seconds:.2f} | {1000 * sim.seconds / n:.0f} | "
            f"{sim.fit_seconds:.2f} | {sim.computed_twice} | {work / JOBS:.2f} |"
        )
    return lines


if __name__ == "__main__":
    print("\n".join(run()))
