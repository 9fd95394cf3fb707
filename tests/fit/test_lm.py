"""The one LM helper (monocap.fit.lm): solves, pads, evaluates each point once, fails loudly,
and its Cholesky implementation takes MINPACK's steps."""

from __future__ import annotations

from dataclasses import replace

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


def _curve_problem(rng: np.random.Generator):
    """A small nonlinear least-squares problem with a ridge, and a random start."""
    m = int(rng.integers(5, 40))
    n = int(min(rng.integers(1, 9), m))
    a, b, c = rng.normal(size=(m, n)), rng.normal(size=m), 0.3 * rng.normal(size=n)

    def residuals(x):
        z = a @ x
        r = np.concatenate([np.sin(z) + 0.3 * z - b, x - c])
        return r, np.vstack([(np.cos(z) + 0.3)[:, None] * a, np.eye(n)])

    return residuals, rng.normal(size=n)


@pytest.mark.parametrize("seed", range(40))
def test_normal_equations_take_minpacks_steps(seed):
    # Same algorithm, other linear algebra: the same evaluations, status and end point.
    residuals, x0 = _curve_problem(np.random.default_rng(seed))
    for options in (lm.LMOptions(100), lm.LMOptions(4), lm.LMOptions(100, xtol=1e-3)):
        ours = lm.solve(residuals, x0, options)
        ref = lm.solve(residuals, x0, replace(options, method="minpack"))
        assert (ours.nfev, ours.status) == (ref.nfev, ref.status)
        np.testing.assert_allclose(ours.x, ref.x, atol=1e-9)
        assert ours.cost == pytest.approx(ref.cost, rel=1e-9, abs=1e-15)


def test_normal_equations_on_rosenbrock_and_a_rank_deficient_start():
    a = lm.solve(_rosenbrock([]), np.array([-1.2, 1.0]), lm.LMOptions(200))
    b = lm.solve(_rosenbrock([]), np.array([-1.2, 1.0]), lm.LMOptions(200, method="minpack"))
    assert a.nfev == b.nfev and a.status == b.status
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)

    # The second unknown moves nothing: J^T J is singular, the step the least-norm one.
    def residuals(x):
        return np.array([x[0] - 2.0, 0.0]), np.array([[1.0, 0.0], [0.0, 0.0]])

    sol = lm.solve(residuals, np.array([0.0, 5.0]))
    np.testing.assert_allclose(sol.x, [2.0, 5.0], atol=1e-9)
    assert sol.status > 0
