"""`run --jobs`' scheduler: workers that prepare frames as fit settles them and then solve
their chunks write the bytes of one sequential refine, and prepare each frame once."""

from __future__ import annotations

import shutil
from concurrent.futures import Future
from pathlib import Path

import pytest
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.pipeline import parallel
from monocap.pipeline.context import context_for_work
from monocap.pipeline.refine import RefineOptions
from monocap.refine import stage as refine_stage
from monocap.refine.stage import Chunking

REFINE = ["--chunk", "3", "--overlap", "1", "--vertices", "60"]
OPTIONS = RefineOptions(chunk=3, overlap=1, vertices=60)


class QueuedPool:
    """A worker run in this process: tasks wait until :meth:`step` runs the oldest one with
    the worker's own session, so a worker stays busy while fit settles frames, as in a run."""

    def __init__(self) -> None:
        self.session: dict = {}
        self.queue: list[tuple] = []
        self.calls: list[tuple[str, tuple]] = []

    def submit(self, fn, *args) -> Future:
        future: Future = Future()
        self.queue.append((fn, args, future))
        return future

    def step(self) -> None:
        if not self.queue:
            return
        fn, args, future = self.queue.pop(0)
        self.calls.append((fn.__name__, args))
        kept, parallel._SESSION = parallel._SESSION, self.session
        try:
            result = fn(*args)  # a failure fails the test here
        finally:
            parallel._SESSION = kept
        future.set_result(result)  # the scheduler's callback may queue the next task


def _files(work: Path, stage: str) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((work / stage).glob("*.npz"))}


@pytest.fixture(scope="module")
def sequential(tmp_path_factory, default_models) -> Path:
    root = tmp_path_factory.mktemp("parallel")
    clip = root / "clip"
    for args in (
        ["synth", str(clip), "--frames", "8", "--size", "320x240", "--seed", "3"],
        ["run", str(clip / "frames"), "--out", str(root / "seq"), "--quiet"]
        + ["--intrinsics", str(clip / "camera.json"), *REFINE],
    ):
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 0, res.output
    return root / "seq"


def _schedule(work: Path, n_workers: int) -> tuple[list[QueuedPool], int]:
    """The scheduler over ``n_workers`` queued workers; each runs one task per frame fit
    settles, then all run to the end."""
    pools = [QueuedPool() for _ in range(n_workers)]
    selected = context_for_work(work).meta.selected()
    workers = [parallel._Worker(p) for p in pools]
    sched = parallel._Scheduler(workers, work, OPTIONS, selected, force=False)
    for i in selected:  # as fit settles them, in order
        sched.frame_settled(i)
        for pool in pools:
            pool.step()
    sched.fit_finished(start_refine=True)
    while any(pool.queue for pool in pools):
        for pool in pools:
            pool.step()
    parts = sched.wait_all()
    return pools, sum(p.computed for p in parts)


@pytest.mark.parametrize("n_workers", [1, 2])
def test_prepared_chunks_write_the_sequential_files(
    sequential, tmp_path, monkeypatch, n_workers
) -> None:
    work = tmp_path / "work"
    shutil.copytree(sequential, work, ignore=shutil.ignore_patterns("refine"))
    views = []
    make_view = refine_stage.make_view
    monkeypatch.setattr(
        refine_stage, "make_view", lambda *a, **k: views.append(1) or make_view(*a, **k)
    )
    pools, computed = _schedule(work, n_workers)
    assert computed >= 6  # the person is refined in (nearly) every frame
    assert _files(work, "refine") == _files(sequential, "refine")
    calls = [c for p in pools for c in p.calls]
    solved = sorted(args[2] for name, args in calls if name == "refine_chunk")
    assert solved == [0, 1, 2]  # 8 frames in chunks of 3
    for pool in pools:
        prepared = [i for name, args in pool.calls if name == "prepare_frames" for i in args[2]]
        assert prepared, "frames are prepared ahead of their chunk"
        assert len(prepared) == len(set(prepared))  # a worker prepares a frame once
        # With two workers the second takes the last window while the first is busy.
        assert any(name == "refine_chunk" for name, _ in pool.calls)
    # A worker makes each view of its windows once, prepared ahead or in the solve.
    selected = context_for_work(work).meta.selected()
    fitted = {p for p, i in enumerate(selected) if (work / "fit" / f"{i:06d}.npz").is_file()}
    chunking = Chunking(OPTIONS.chunk, OPTIONS.overlap)
    expected = 0
    for pool in pools:
        held = set()
        for name, args in pool.calls:
            if name == "refine_chunk":
                held.update(range(*chunking.window(args[2], len(selected))))
        expected += len(held & fitted)
    assert len(views) == expected


def test_a_resumed_run_prepares_nothing(sequential, tmp_path) -> None:
    work = tmp_path / "work"
    shutil.copytree(sequential, work)
    before = _files(work, "refine")
    pools, computed = _schedule(work, 2)
    assert computed == 0
    assert not [c for p in pools for c in p.calls if c[0] == "prepare_frames"]
    assert _files(work, "refine") == before


class HeldPool:
    """A worker whose tasks run nowhere: the test ends them, oldest first."""

    def __init__(self) -> None:
        self.pending: list[tuple[str, Future]] = []
        self.calls: list[tuple[str, tuple]] = []

    def submit(self, fn, *args) -> Future:
        future: Future = Future()
        self.pending.append((fn.__name__, future))
        self.calls.append((fn.__name__, args))
        return future

    def end(self, name: str | None = None, every: bool = True) -> None:
        """End its oldest running task (named ``name``, if given); with ``every``, also
        those the scheduler hands out then, until none is left."""
        while any(name in (None, n) for n, _ in self.pending):
            i = next(k for k, (n, _) in enumerate(self.pending) if name in (None, n))
            self.pending.pop(i)[1].set_result(parallel.TaskResult(0.0))
            if not every:
                return

    def solved(self) -> list[int]:
        return [args[2] for name, args in self.calls if name == "refine_chunk"]

    def prepared(self) -> set[int]:
        return {i for name, args in self.calls if name == "prepare_frames" for i in args[2]}


def _held(tmp_path: Path) -> tuple[parallel._Scheduler, list[HeldPool]]:
    """Two held workers on 100 frames in chunks of 32 with 8 frames of context: windows
    [0, 40), [24, 72), [56, 100), [88, 100)."""
    pools = [HeldPool(), HeldPool()]
    workers = [parallel._Worker(p) for p in pools]
    options = RefineOptions(chunk=32, overlap=8)
    sched = parallel._Scheduler(workers, tmp_path, options, list(range(100)), force=False)
    sched.any_result = True  # (no fit files in this work directory)
    return sched, pools


def test_a_worker_leaves_the_chunk_after_another_workers_to_it(tmp_path) -> None:
    sched, pools = _held(tmp_path)
    for i in range(100):
        sched.frame_settled(i)
        # The first worker is slower than fit: one task per four frames, and its solve of
        # chunk 0 lasts until frame 63.
        solving = pools[0].pending and pools[0].pending[0][0] == "refine_chunk"
        if i % 4 == 3 and (i >= 63 or not solving):
            pools[0].end(every=False)
        pools[1].end("prepare_frames")
    # While the first worker solved chunk 0, the second (let in once fit was in the last
    # window) took chunk 2, not chunk 1, whose first 16 frames the first one holds.
    assert pools[0].solved()[:2] == [0, 1] and pools[1].solved() == [2]
    assert min(pools[1].prepared()) == 56
    sched.fit_finished(start_refine=True)
    while any(p.pending for p in pools):
        for p in pools:
            p.end(every=False)
    assert sorted(pools[0].solved() + pools[1].solved()) == [0, 1, 2, 3]
    assert sched.wait_all() == [None] * 4
