"""Writes done in a background thread, in order, with a bounded number pending.

Compressing and writing a detect record (about 1 MB of float16 maps deflated to ~30 kB)
costs several milliseconds that zlib spends outside the GIL, so the driver hands each
record to this writer and goes on with the next frame. At most ``depth`` writes wait, so
memory stays flat; the first failed write is raised at the next :meth:`submit` or at
:meth:`close`, never lost.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


class BackgroundWriter:
    """One writer thread; ``submit(fn, *args)`` queues a call, ``close()`` waits for all."""

    def __init__(self, depth: int = 2) -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, not {depth}")
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="writer")
        self._slots = threading.BoundedSemaphore(depth)
        self._pending: list[Future] = []

    def _check(self) -> None:
        done = [f for f in self._pending if f.done()]
        self._pending = [f for f in self._pending if not f.done()]
        for f in done:
            f.result()  # raises the write's exception

    def submit(self, fn: Callable[..., Any], *args: Any) -> None:
        """Queue ``fn(*args)``; blocks while ``depth`` calls are still pending."""
        self._check()
        self._slots.acquire()
        try:
            future = self._pool.submit(fn, *args)
        except BaseException:
            self._slots.release()
            raise
        future.add_done_callback(lambda _: self._slots.release())
        self._pending.append(future)

    def close(self) -> None:
        """Wait for every queued call; raise the first one's exception, if any."""
        self._pool.shutdown(wait=True)
        pending, self._pending = self._pending, []
        for f in pending:
            f.result()

    def __enter__(self) -> BackgroundWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
