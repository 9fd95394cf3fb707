"""The temporal baseline refine is measured against: a zero-phase Butterworth low-pass.

A 4th-order Butterworth at 6 Hz, run forwards and backwards (scipy ``filtfilt``), is the
default smoothing of FreeMoCap and most markerless pipelines. refine must beat it, so the
benchmark and the accuracy tool report it beside refine in the same run.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt

__all__ = ["butterworth"]


def _fill_gaps(col: np.ndarray) -> np.ndarray:
    """Linearly interpolate the NaNs of one finite-somewhere series (F,), holding its ends."""
    ok = np.isfinite(col)
    if ok.all():
        return col
    idx = np.arange(col.shape[0])
    return np.interp(idx, idx[ok], col[ok])


def _odd_extend(col: np.ndarray, pad: int) -> tuple[np.ndarray, int]:
    """Reflect (F,) about its end values until it has ``pad`` extra frames on each side.

    Returns the extended series and the index of col[0] in it. Odd reflection keeps a
    straight line straight, so a short sequence gets the same padding filtfilt gives a long
    one instead of a truncated pad (which sent a 2-frame ramp off by its own height).
    """
    ext, start = col, 0
    while ext.shape[0] - 1 < pad:
        head = 2.0 * ext[0] - ext[1:][::-1]
        tail = 2.0 * ext[-1] - ext[:-1][::-1]
        start += head.shape[0]
        ext = np.concatenate([head, ext, tail])
    return ext, start


def butterworth(x: np.ndarray, fps: float, cutoff_hz: float = 6.0, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass along the first axis.

    Args:
        x: (F, ...) float array, any unit (metres, pixels, radians); frames on axis 0.
            NaN marks a missing value: it is bridged linearly (ends held) for the filter
            and stays NaN in the result, so a gap never drags its neighbours to zero.
        fps: frames per second of the sequence, > 0.
        cutoff_hz: -3 dB frequency in Hz, > 0. At or above the Nyquist frequency
            (fps / 2) nothing can be removed and the input is returned unchanged.
        order: filter order (>= 1); forward-backward doubles the effective order.

    Returns:
        Array of x's shape, float64: each series filtered with ``scipy.signal.filtfilt``
        (its default odd padding of 3 (order + 1) frames; a shorter sequence is first
        extended by repeated odd reflection). Sequences of fewer than 2 frames, and series
        with fewer than 2 finite values, are returned as they are (as float64).

    Raises:
        ValueError: fps, cutoff_hz or order out of range (a caller's bug, not bad data).
    """
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    if not cutoff_hz > 0:
        raise ValueError(f"cutoff_hz must be > 0, got {cutoff_hz}")
    if order < 1:
        raise ValueError(f"order must be >= 1, got {order}")
    arr = np.array(x, dtype=np.float64, copy=True)
    n_frames = arr.shape[0] if arr.ndim else 0
    wn = cutoff_hz / (0.5 * fps)
    if n_frames < 2 or wn >= 1.0:
        return arr
    b, a = butter(order, wn, btype="low")
    cols = arr.reshape(n_frames, -1)
    out = cols.copy()
    padlen = 3 * max(len(a), len(b))
    for c in range(cols.shape[1]):
        col = cols[:, c]
        ok = np.isfinite(col)
        if ok.sum() < 2:
            continue
        ext, start = _odd_extend(_fill_gaps(col), padlen)
        filt = filtfilt(b, a, ext, padlen=padlen)[start : start + n_frames]
        out[:, c] = np.where(ok, filt, np.nan)
    return out.reshape(arr.shape)
