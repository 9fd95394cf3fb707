"""bench/timeline.py: a worker's busy seconds within a phase and the frames two workers
both computed, from the scheduler's spans."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.timeline import Sampler, busy_seconds, computed_frames, computed_twice

from monocap.pipeline.parallel import Span


def test_busy_seconds_clip_the_tasks_to_the_phase() -> None:
    spans = [
        Span(0, "prepare", (0, 1), 1.0, 3.0, 0.5),
        Span(0, "solve", (0,), 4.0, 9.0, 4.0),
        Span(1, "prepare", (2,), 0.0, 10.0, 1.0),
    ]
    assert busy_seconds(spans, 0, 2.0, 5.0) == 2.0  # 1 s of the prepare, 1 s of the solve
    assert busy_seconds(spans, 0, 9.0, 12.0) == 0.0
    assert busy_seconds(spans, 1, 2.0, 5.0) == 3.0
    assert busy_seconds(spans, 2, 0.0, 10.0) == 0.0


def test_frames_of_windows_solved_by_two_workers_count_twice() -> None:
    # Frames 10, 12, ... at positions 0, 1, ...; chunk 0 holds positions [0, 5), chunk 1
    # [3, 8): worker 0 prepared positions 0 and 1 and solved chunk 0, worker 1 solved 1.
    position = {10 + 2 * p: p for p in range(8)}
    windows = {0: (0, 5), 1: (3, 8)}
    spans = [
        Span(0, "prepare", (10, 12), 0.0, 1.0, 0.1),
        Span(0, "solve", (0,), 1.0, 2.0, 0.5),
        Span(1, "solve", (1,), 1.0, 2.0, 0.5),
    ]
    held = computed_frames(spans, windows, position)
    assert held == {0: {0, 1, 2, 3, 4}, 1: {3, 4, 5, 6, 7}}
    assert computed_twice(held) == 2
    one = computed_frames([*spans[:2], Span(0, "solve", (1,), 2.0, 3.0, 0.5)], windows, position)
    assert computed_twice(one) == 0


def test_the_sampler_reads_cpu_between_the_nearest_samples() -> None:
    s = Sampler(samples=[(0.0, 0.0, 0.0), (1.0, 0.5, 1.0), (2.0, 1.5, 1.25)])
    assert s.between(0.1, 1.9) == (1.5, 1.25)
    assert s.between(0.9, 1.2) == (0.0, 0.0)
