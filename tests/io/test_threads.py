import numpy as np
import pytest

from monocap.io.threads import _controls, _loaded_openblas, blas_threads


def _counts() -> list[int]:
    return [int(fns[1]()) for p in _loaded_openblas() if (fns := _controls(p)) is not None]


def test_blas_threads_sets_and_restores_every_loaded_openblas():
    before = _counts()
    if not before:
        pytest.skip("no OpenBLAS with thread controls is loaded (not Linux, or another BLAS)")
    a = np.random.default_rng(0).normal(size=(64, 64))
    with blas_threads(1):
        assert _counts() == [1] * len(before)
        inside = a @ a.T
    assert _counts() == before
    np.testing.assert_allclose(inside, a @ a.T)


def test_blas_threads_restores_after_an_error():
    before = _counts()
    with pytest.raises(RuntimeError), blas_threads(1):
        raise RuntimeError("stage failed")
    assert _counts() == before
