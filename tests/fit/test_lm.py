"""The one LM helper (monocap.fit.lm): solves, pads, evaluates each point once, fails loudly."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.errors import FrameError
from monocap.fit import lm


def _rosenbrock(calls: list):
    def residuals(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calls.append(x.copy())
        r = np.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])
        jac = np.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])
        return r, jac

    return residuals


def test_solves_and_evaluates_each_point_once():
    calls: list = []
    sol = lm.solve(_rosenbrock(calls), np.array([-1.2, 1.0]), lm.LMOptions(max_nfev=200))
    np.testing.assert_allclose(sol.x, [1.0, 1.0], atol=1e-6)
    assert sol.cost < 1e-12 and sol.status > 0
    keys = [c.tobytes() for c in calls]
    assert len(keys) == len(set(keys))  # residuals and Jacobian at one x from one call


def test_finite_differences_agree():
    sol = lm.solve(_rosenbrock([]), np.array([-1.2, 1.0]), lm.LMOptions(200, jacobian="finite"))
    np.testing.assert_allclose(sol.x, [1.0, 1.0], atol=1e-4)


def test_fewer_rows_than_unknowns_are_padded():
    # One residual, three unknowns: MINPACK alone would refuse (M < N).
    def residuals(x):
        return np.array([x.sum() - 3.0]), np.ones((1, 3))

    sol = lm.solve(residuals, np.zeros(3))
    assert abs(sol.x.sum() - 3.0) < 1e-9
    r, jac = lm.padded(np.ones(1), np.ones((1, 3)), 3)
    assert r.tolist() == [1.0, 0.0, 0.0] and jac.shape == (3, 3)


def test_no_unknowns_and_non_finite_starts():
    sol = lm.solve(lambda x: (np.array([2.0]), np.zeros((1, 0))), np.zeros(0))
    assert sol.cost == 2.0 and sol.nfev == 0
    with pytest.raises(FrameError, match="not finite"):
        lm.solve(lambda x: (np.array([np.nan]), np.ones((1, 1))), np.zeros(1))
    with pytest.raises(ValueError):
        lm.LMOptions(max_nfev=0)
