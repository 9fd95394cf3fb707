"""Read ahead of a consumer: an iterator's items produced in a background thread.

Decoding a 1080p video frame costs about 6 ms of CPU that OpenCV spends outside the GIL, so
decoding the next frames while the current one is processed keeps a second core busy. The
queue is bounded (``depth`` items), so memory stays flat however long the source is.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from typing import TypeVar

T = TypeVar("T")

_END = object()


class _Raised:
    """The producer's exception, carried to the consumer."""

    def __init__(self, err: BaseException) -> None:
        self.err = err


def prefetch(items: Iterator[T], depth: int = 2) -> Iterator[T]:
    """Yield ``items`` in order, computing up to ``depth`` of them ahead in a thread.

    An exception raised by ``items`` is raised here, at the position where it occurred.
    Closing this generator early (``break`` in the consumer) stops the producer after the
    item it is working on and closes ``items``.
    """
    if depth < 1:
        raise ValueError(f"depth must be >= 1, not {depth}")
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(value: object) -> bool:
        while not stop.is_set():
            try:
                q.put(value, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put(item):
                    break
        except BaseException as err:  # noqa: BLE001 - handed to the consumer, re-raised there
            put(_Raised(err))
        else:
            put(_END)
        finally:
            close = getattr(items, "close", None)
            if close is not None and stop.is_set():
                close()

    worker = threading.Thread(target=produce, name="prefetch", daemon=True)
    worker.start()
    try:
        while True:
            value = q.get()
            if value is _END:
                return
            if isinstance(value, _Raised):
                raise value.err
            yield value
    finally:
        stop.set()
        worker.join()
