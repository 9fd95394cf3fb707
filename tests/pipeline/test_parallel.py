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
