"""bench/schedule.py: the modelled run of the real scheduler, and the costs read off a
measured run's spans."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.schedule import Costs, costs_from, simulate

from monocap.pipeline.parallel import Span
from monocap.pipeline.refine import RefineOptions
from monocap.refine.stage import Chunking


def test_one_chunk_is_fit_then_its_solve() -> None:
    # Free preparations: fit alone on one core (20 s), then the solve of the 20-frame window.
    sim = simulate(20, Costs(fit=1.0, prepare=0.0, solve=1.0))
    assert sim.fit_seconds == pytest.approx(20.0)
    assert sim.seconds == pytest.approx(40.0)
    assert sim.chunks == ((0,), ())
    assert sim.computed_twice == 0


def test_runnable_processes_share_the_cores() -> None:
    # One chunk of 4 frames, no context; fit's frames and the worker's preparations 1 s
    # each. One core: all 8 s of work in turn. Two: the worker prepares each frame while fit
    # does the next, and the last one in the solve, after fit's last frame.
    options = RefineOptions(chunk=4, overlap=0)
    one = simulate(4, Costs(fit=1.0, prepare=1.0, solve=0.0), cores=1, options=options)
    two = simulate(4, Costs(fit=1.0, prepare=1.0, solve=0.0), cores=2, options=options)
    assert one.seconds == pytest.approx(8.0)
    assert two.seconds == pytest.approx(5.0)


@pytest.mark.parametrize("n", [33, 100, 300])
def test_the_model_is_no_faster_than_its_work_allows(n) -> None:
    costs = Costs(fit=0.046, prepare=0.065, solve=0.0165)
    sim = simulate(n, costs)
    chunking = Chunking(RefineOptions().chunk, RefineOptions().overlap)
    n_chunks = -(-n // chunking.size)
    windows = [chunking.window(c, n) for c in range(n_chunks)]
    work = n * costs.fit + (n + sim.computed_twice) * costs.prepare
    work += sum(hi - lo for lo, hi in windows) * costs.solve
    assert sim.seconds >= work / 2 - 1e-9 and sim.seconds >= n * costs.fit
    assert sorted(c for w in sim.chunks for c in w) == list(range(n_chunks))
    assert sim.computed_twice >= 0


def test_costs_are_read_off_the_spans() -> None:
    # Worker 0 prepared frames 0-3 (0.4 s), then solved chunk 0 over [0, 6) in 0.8 s: 2
    # frames it did not hold (0.2 s of preparing), 0.6 s of solving 6 window frames.
    spans = [
        Span(0, "prepare", (0, 1, 2, 3), 0.0, 1.0, 0.4),
        Span(0, "solve", (0,), 1.0, 2.0, 0.8),
    ]
    costs = costs_from(spans, {0: (0, 6)}, {i: i for i in range(6)}, fit_per_frame=0.05)
    assert costs.fit == 0.05
    assert costs.prepare == pytest.approx(0.1)
    assert costs.solve == pytest.approx(0.1)
