"""The one Levenberg-Marquardt helper: MINPACK's LM (scipy) on a residual function.

``solve(residuals, x0, LMOptions(...)) -> LMResult`` minimises ``0.5 * sum(r(x)**2)`` where
``residuals(x)`` returns ``(r (M,), J (M, N))`` together, as every term of the objective
computes them (:mod:`monocap.fit.terms`). Each ``x`` is evaluated once: scipy asks for the
residuals and then the Jacobian at the same point, and both come from one call. Rows are
padded with zeros to ``M >= N``, which MINPACK needs and which changes neither the minimum
nor the steps. Used by fit's stages and sequence shape; refine's tracker is moving onto it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy.optimize import least_squares

from monocap.errors import FrameError

ResidualFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


class Jacobian(str, Enum):
    """``analytic``: the residual function's J; ``finite``: scipy's 2-point differences (the
    benchmark's baseline, to measure what the analytic Jacobian saves)."""

    analytic = "analytic"
    finite = "finite"


@dataclass(frozen=True)
class LMOptions:
    """Stopping rules (scipy's ``max_nfev``, ``xtol``, ``ftol``) and the Jacobian to use."""

    max_nfev: int = 100
    xtol: float = 1e-6
    ftol: float = 1e-6
    jacobian: Jacobian = Jacobian.analytic

    def __post_init__(self) -> None:
        object.__setattr__(self, "jacobian", Jacobian(self.jacobian))
        if self.max_nfev < 1:
            raise ValueError(f"max_nfev must be >= 1, not {self.max_nfev}")


@dataclass(frozen=True)
class LMResult:
    """``x`` (N,) at the end, ``cost`` 0.5 * sum(r**2) there, residual evaluations, and
    scipy's ``status`` (> 0: converged by a tolerance or max_nfev reached is 0)."""

    x: np.ndarray
    cost: float
    nfev: int
    status: int


def padded(r: np.ndarray, jac: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``r`` (M,) and ``jac`` (M, n) with zero rows appended up to M = n."""
    if len(r) >= n:
        return r, jac
    pad = n - len(r)
    return np.concatenate([r, np.zeros(pad)]), np.concatenate([jac, np.zeros((pad, n))])


def solve(residuals: ResidualFn, x0: np.ndarray, options: LMOptions | None = None) -> LMResult:
    """Minimise ``0.5 * |residuals(x)[0]|^2`` from ``x0`` (N,) (module docstring).

    Raises :class:`FrameError` when the residuals are not finite at ``x0`` (the frame's data
    cannot be fitted; scipy would raise a ValueError).
    """
    o = options or LMOptions()
    x0 = np.asarray(x0, dtype=np.float64)
    n = len(x0)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key not in cache:
            cache.clear()  # only the latest point is asked for again
            cache[key] = padded(*residuals(x), n)
        return cache[key]

    r0 = evaluate(x0)[0]
    if not np.all(np.isfinite(r0)):
        raise FrameError("the objective is not finite at the starting point")
    if n == 0:
        return LMResult(x0, 0.5 * float(r0 @ r0), 0, 1)
    jac = (lambda x: evaluate(x)[1]) if o.jacobian is Jacobian.analytic else "2-point"
    sol = least_squares(
        lambda x: evaluate(x)[0],
        x0,
        jac=jac,
        method="lm",
        max_nfev=o.max_nfev,
        xtol=o.xtol,
        ftol=o.ftol,
    )
    return LMResult(sol.x, float(sol.cost), int(sol.nfev), int(sol.status))
