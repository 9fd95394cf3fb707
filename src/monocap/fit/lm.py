"""The one Levenberg-Marquardt helper: Moré's trust-region LM on a residual function.

``solve(residuals, x0, LMOptions(...)) -> LMResult`` minimises ``0.5 * sum(r(x)**2)`` where
``residuals(x)`` returns ``(r (M,), J (M, N))`` together, as every term of the objective
computes them (:mod:`monocap.fit.terms`). Each ``x`` is evaluated once.

Two implementations of one algorithm (``LMOptions.method``):

- ``minpack``: ``scipy.optimize.least_squares(method="lm")``, MINPACK's ``lmder``. Rows are
  padded with zeros to ``M >= N``, which MINPACK needs and which changes neither the minimum
  nor the steps. Finite differences (``Jacobian.finite``) always go this way.
- ``normal`` (default): the same algorithm step for step (Moré 1978, as MINPACK codes it:
  column-norm scaling, the trust region's updates, ``lmpar``'s safeguarded Newton search for
  the damping, the ftol / xtol / gtol tests and scipy's status codes), with each step solved
  from the Cholesky factor of ``J^T J + par D^2`` instead of MINPACK's unblocked QR of J.
  The QR cost O(M N^2) in scalar code per iteration; ``J^T J`` is one BLAS call. Iterates
  agree with MINPACK's to rounding (tests/fit/test_lm.py); the normal equations square
  J's condition number, which the fit's priors keep far from double precision's limit.

Used by fit's stages and sequence shape.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy.linalg.lapack import dpotrs, dtrtrs

from monocap.errors import FrameError

ResidualFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


class Method(str, Enum):
    """``normal``: Moré's LM with Cholesky steps (module docstring); ``minpack``: scipy's."""

    normal = "normal"
    minpack = "minpack"


class Jacobian(str, Enum):
    """``analytic``: the residual function's J; ``finite``: scipy's 2-point differences (the
    benchmark's baseline, to measure what the analytic Jacobian saves)."""

    analytic = "analytic"
    finite = "finite"


@dataclass(frozen=True)
class LMOptions:
    """Stopping rules (scipy's ``max_nfev``, ``xtol``, ``ftol``), the Jacobian and the
    implementation (:class:`Method`) to use."""

    max_nfev: int = 100
    xtol: float = 1e-6
    ftol: float = 1e-6
    jacobian: Jacobian = Jacobian.analytic
    method: Method = Method.normal

    def __post_init__(self) -> None:
        object.__setattr__(self, "jacobian", Jacobian(self.jacobian))
        object.__setattr__(self, "method", Method(self.method))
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
    if o.method is Method.normal and o.jacobian is Jacobian.analytic:
        r0, j0 = residuals(x0)
        if not np.all(np.isfinite(r0)):
            raise FrameError("the objective is not finite at the starting point")
        if n == 0:
            return LMResult(x0, 0.5 * float(r0 @ r0), 0, 1)
        return _more(residuals, x0, np.asarray(r0, float), np.asarray(j0, float), o)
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
    from scipy.optimize import least_squares  # here: its import costs 0.3 s (normal needs none)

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


# Moré's trust-region LM (MINPACK lmder's algorithm), steps from Cholesky factors.
FACTOR = 100.0  # the initial step bound, times |D x0| (MINPACK's and scipy's factor)
GTOL = 1e-8  # scipy's default gradient tolerance
_TINY = np.finfo(np.float64).tiny
_EPS = np.finfo(np.float64).eps


def _norm(v: np.ndarray) -> float:
    """``|v|`` of a vector (N,), as np.linalg.norm computes it (sqrt of v.v), without its
    argument checks: the LM takes many norms of small vectors per step."""
    return math.sqrt(v.dot(v))


def _cho_solve(low: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(L L^T)^-1 b`` for the lower factor ``low`` (N, N): LAPACK's potrs, as
    scipy.linalg.cho_solve calls it, without its checks and batching."""
    return dpotrs(low, b, lower=1)[0]


def _cholesky(a: np.ndarray) -> np.ndarray | None:
    """Lower Cholesky factor of ``a`` (N, N), None when ``a`` is not positive definite."""
    try:
        return np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return None


def _inv_norm2(low: np.ndarray, v: np.ndarray) -> float:
    """``|L^-1 v|^2`` = ``v^T (L L^T)^-1 v`` for the lower factor ``low``."""
    # scipy.linalg.solve_triangular's own call for a C-ordered factor: the transposed system.
    y = dtrtrs(low.T, v, lower=0, trans=1)[0]
    return float(y @ y)


def _lm_parameter(
    a: np.ndarray,
    g: np.ndarray,
    jac: np.ndarray,
    r: np.ndarray,
    diag: np.ndarray,
    delta: float,
    par: float,
) -> tuple[float, np.ndarray]:
    """MINPACK's lmpar on the normal equations: ``par >= 0`` and ``x`` solving
    ``(J^T J + par D^2) x = J^T r`` with ``|D x|`` within 10 % of ``delta`` (or par = 0
    when the Gauss-Newton step is shorter). ``a`` = J^T J (N, N), ``g`` = J^T r (N,)."""
    low = _cholesky(a)
    if low is None:  # singular: the least-norm Gauss-Newton step, no lower bound
        x = np.linalg.lstsq(jac, r, rcond=None)[0]
    else:
        x = _cho_solve(low, g)
    dx = diag * x
    dxnorm = _norm(dx)
    fp = dxnorm - delta
    if fp <= 0.1 * delta:
        return 0.0, x
    parl = 0.0
    if low is not None:
        temp = _inv_norm2(low, diag * dx / dxnorm)
        parl = fp / delta / temp
    gnorm = _norm(g / diag)
    paru = gnorm / delta
    if paru == 0.0:
        paru = _TINY / min(delta, 0.1)
    par = min(max(par, parl), paru)
    if par == 0.0:
        par = gnorm / dxnorm
    d2 = diag * diag
    for it in range(1, 11):
        if par == 0.0:
            par = max(_TINY, 0.001 * paru)
        low = _cholesky(a + np.diag(par * d2))
        if low is None:  # not positive definite to rounding: damp harder
            parl = max(parl, par)
            par = max(10.0 * par, _TINY)
            continue
        x = _cho_solve(low, g)
        dx = diag * x
        dxnorm = _norm(dx)
        temp, fp = fp, dxnorm - delta
        if abs(fp) <= 0.1 * delta or (parl == 0.0 and fp <= temp < 0.0) or it == 10:
            break
        parc = fp / delta / _inv_norm2(low, diag * dx / dxnorm)
        if fp > 0.0:
            parl = max(parl, par)
        elif fp < 0.0:
            paru = min(paru, par)
        par = max(parl, par + parc)
    return par, x


# MINPACK's info codes as scipy reports them (scipy's FROM_MINPACK_TO_COMMON); 6-8 (a
# tolerance below machine precision) count as the matching test.
_STATUS = {1: 2, 2: 3, 3: 4, 4: 1, 5: 0, 6: 2, 7: 3, 8: 1}


def _more(
    residuals: ResidualFn, x: np.ndarray, r: np.ndarray, jac: np.ndarray, o: LMOptions
) -> LMResult:
    """MINPACK ``lmder``'s iteration from ``x`` (N,) with ``r``, ``jac`` there (module
    docstring); the comments name MINPACK's variables where ours differ."""
    fnorm = _norm(r)
    nfev, it, par = 1, 1, 0.0
    diag = np.ones(len(x))
    delta = xnorm = 0.0
    info = 0
    while not info:
        acnorm = np.sqrt(np.add.reduce(jac * jac, axis=0))  # J's column norms (MINPACK wa2)
        if it == 1:
            diag = np.where(acnorm == 0.0, 1.0, acnorm)
            xnorm = _norm(diag * x)
            delta = FACTOR * xnorm if xnorm else FACTOR
        g = jac.T @ r
        gnorm = 0.0
        if fnorm != 0.0:
            live = acnorm != 0.0
            if np.any(live):
                gnorm = float(np.max(np.abs(g[live]) / acnorm[live])) / fnorm
        if gnorm <= GTOL:
            info = 4
            break
        diag = np.maximum(diag, acnorm)
        a = jac.T @ jac
        while True:
            par, step = _lm_parameter(a, g, jac, r, diag, delta, par)
            step = -step
            x_new = x + step
            pnorm = _norm(diag * step)
            if it == 1:
                delta = min(delta, pnorm)
            r_new, jac_new = residuals(x_new)
            r_new = np.asarray(r_new, float)
            nfev += 1
            fnorm1 = _norm(r_new)
            if not np.isfinite(fnorm1):
                fnorm1 = np.inf
            actred = 1.0 - (fnorm1 / fnorm) ** 2 if 0.1 * fnorm1 < fnorm else -1.0
            temp1 = _norm(jac @ step) / fnorm
            temp2 = np.sqrt(par) * pnorm / fnorm
            prered = temp1 * temp1 + temp2 * temp2 / 0.5
            dirder = -(temp1 * temp1 + temp2 * temp2)
            ratio = actred / prered if prered != 0.0 else 0.0
            if ratio <= 0.25:
                temp = 0.5 if actred >= 0.0 else 0.5 * dirder / (dirder + 0.5 * actred)
                if 0.1 * fnorm1 >= fnorm or temp < 0.1:
                    temp = 0.1
                delta = temp * min(delta, pnorm / 0.1)
                par /= temp
            elif par == 0.0 or ratio >= 0.75:
                delta = pnorm / 0.5
                par *= 0.5
            accepted = ratio >= 1e-4
            if accepted:
                x, r, jac = x_new, r_new, np.asarray(jac_new, float)
                xnorm = _norm(diag * x)
                fnorm = fnorm1
                it += 1
            if abs(actred) <= o.ftol and prered <= o.ftol and 0.5 * ratio <= 1.0:
                info = 1
            if delta <= o.xtol * xnorm:
                info += 2
            if not info and nfev >= o.max_nfev:
                info = 5
            if not info:
                if abs(actred) <= _EPS and prered <= _EPS and 0.5 * ratio <= 1.0:
                    info = 6
                elif delta <= _EPS * xnorm:
                    info = 7
                elif gnorm <= _EPS:
                    info = 8
            if info or accepted:
                break
    return LMResult(x, 0.5 * float(r @ r), nfev, _STATUS[info])
