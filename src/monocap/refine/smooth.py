"""Confidence-weighted smoothing of the parameters no pixel term refines: fingers, expression.

For each channel x (one finger rotation component, one expression weight) over a window:

    min  sum_f c_f (x_f - y_f)^2 + w_v sum_f (x_{f+1} - x_f)^2
         + w_a sum_f (x_{f+1} - 2 x_f + x_{f-1})^2 + w_0 sum_f x_f^2

with y the fit's values and c_f the detection confidence of the part (hand, face) in frame f.
Where the part is lost (c = 0) the data term vanishes: inside a gap the value bridges
smoothly from one side to the other, at a window end it holds (the velocity term), and
only over a long loss does the tiny w_0 ease it to neutral. It never drops to zero for a
frame and jumps back, as the fit's per-frame result does. The problem is linear: one
banded solve for all channels of a part.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solveh_banded


def smooth_channels(
    y: np.ndarray,
    conf: np.ndarray,
    w_velocity: float,
    w_accel: float,
    w_zero: float = 1e-3,
    joined: np.ndarray | None = None,
) -> np.ndarray:
    """Smoothed ``y (F, C)`` (module docstring); ``conf (F,)`` in [0, 1].

    ``joined (F-1,) bool``: whether frames f and f+1 belong to one shot (False at a cut:
    no velocity or acceleration term spans it). Returns ``(F, C) float64``.
    """
    y = np.asarray(y, np.float64)
    n = y.shape[0]
    if n == 0:
        return y.copy()
    c = np.clip(np.nan_to_num(np.asarray(conf, np.float64)), 0.0, 1.0)
    j = np.ones(max(n - 1, 0), bool) if joined is None else np.asarray(joined, bool)
    # Upper banded form (bandwidth 2) of the normal matrix A; rhs = c y.
    ab = np.zeros((3, n))
    ab[2] = c + w_zero
    for f in range(n - 1):  # velocity: (x_{f+1} - x_f)^2
        if j[f]:
            ab[2, f] += w_velocity
            ab[2, f + 1] += w_velocity
            ab[1, f + 1] -= w_velocity
    for m in range(1, n - 1):  # acceleration: (x_{m-1} - 2 x_m + x_{m+1})^2
        if j[m - 1] and j[m]:
            idx = (m - 1, m, m + 1)
            coef = (1.0, -2.0, 1.0)
            for p in range(3):
                for q in range(p, 3):
                    ab[2 - (q - p), idx[q]] += w_accel * coef[p] * coef[q]
    rhs = c[:, None] * np.nan_to_num(y)
    return solveh_banded(ab, rhs)
