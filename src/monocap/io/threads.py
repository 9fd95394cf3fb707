"""BLAS thread pools held to one thread while a stage runs on its one core.

numpy, scipy and OpenCV each load their own OpenBLAS, and each starts one thread per core.
Fit and refine multiply small matrices (a refine window's 72 x 72 blocks, fit's Jacobians),
where a second BLAS thread saves nothing and its spinning costs a core: refine used 4.4x
the CPU time with two threads on a busy 2-core machine, and under ``run --jobs 2`` the
workers' pools fight each other. Same results: BLAS gives each thread whole output blocks
(fit's records came out byte-identical; refine's costs differed in the 11th digit, where a
threaded dot product sums in another order).

:func:`blas_threads` sets the count through the libraries' own ``*_set_num_threads``
entry points (found in the loaded shared objects, Linux) and puts it back afterwards, so
the library API leaves a caller's process as it found it. Elsewhere it does nothing.
"""

from __future__ import annotations

import ctypes
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

log = logging.getLogger(__name__)

# (setter, getter) names: numpy's 64-bit-integer build, scipy's, then plain OpenBLAS.
_ENTRY_POINTS = (
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
)


def _loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries mapped into this process (Linux; else none)."""
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    paths = {line.split()[-1] for line in lines if "openblas" in line.lower()}
    return sorted(p for p in paths if p.startswith("/"))


@lru_cache(maxsize=16)
def _controls(path: str) -> tuple[object, object] | None:
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        return None
    for setter, getter in _ENTRY_POINTS:
        if hasattr(lib, setter) and hasattr(lib, getter):
            set_fn, get_fn = getattr(lib, setter), getattr(lib, getter)
            set_fn.argtypes, set_fn.restype = [ctypes.c_int], None
            get_fn.argtypes, get_fn.restype = [], ctypes.c_int
            return set_fn, get_fn
    return None


@contextmanager
def blas_threads(n: int = 1) -> Iterator[None]:
    """Within the block, every OpenBLAS loaded (numpy's, scipy's, OpenCV's) uses ``n``
    threads; the counts before are restored on exit. Libraries loaded inside the block are
    not covered: import what the block uses first."""
    before = []
    for path in _loaded_openblas():
        fns = _controls(path)
        if fns is None:
            continue
        set_fn, get_fn = fns
        before.append((set_fn, int(get_fn())))
        set_fn(n)
    log.debug("BLAS threads set to %d in %d libraries", n, len(before))
    try:
        yield
    finally:
        for set_fn, count in before:
            set_fn(count)
