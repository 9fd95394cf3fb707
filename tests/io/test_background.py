"""prefetch and BackgroundWriter: order kept, errors raised where they belong, bounded."""

from __future__ import annotations

import threading

import pytest

from monocap.io.prefetch import prefetch


def test_items_in_order() -> None:
    assert list(prefetch(iter(range(100)), depth=3)) == list(range(100))
    assert list(prefetch(iter([]))) == []


def test_error_raised_at_its_position() -> None:
    def items():
        yield 1
        yield 2
        raise KeyError("broken")

    got = []
    with pytest.raises(KeyError, match="broken"):
        for x in prefetch(items()):
            got.append(x)
    assert got == [1, 2]


def test_early_stop_closes_the_producer_and_reads_boundedly() -> None:
    made, closed = [], threading.Event()

    def items():
        try:
            for i in range(1000):
                made.append(i)
                yield i
        finally:
            closed.set()

    it = prefetch(items(), depth=2)
    assert next(it) == 0
    it.close()
    assert closed.wait(5)
    assert len(made) <= 5  # the one taken, two queued, one waiting to be queued


def test_depth_must_be_positive() -> None:
    with pytest.raises(ValueError):
        list(prefetch(iter([1]), depth=0))


def test_background_writer_runs_in_order_and_raises_failures() -> None:
    from monocap.io.background import BackgroundWriter

    done = []
    with BackgroundWriter(depth=2) as w:
        for i in range(50):
            w.submit(done.append, i)
    assert done == list(range(50))

    def fail(x):
        raise OSError(f"disk full at {x}")

    w = BackgroundWriter(depth=1)
    w.submit(fail, 3)
    with pytest.raises(OSError, match="disk full at 3"):
        for i in range(100):  # the failure surfaces at a later submit or at close
            w.submit(done.append, i)
        w.close()
