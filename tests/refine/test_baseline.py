import numpy as np
import pytest
from scipy.signal import butter, filtfilt

from monocap.refine.baseline import butterworth


def test_matches_filtfilt_and_keeps_shape():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(120, 18, 3))
    y = butterworth(x, fps=30.0)
    assert y.shape == x.shape and y.dtype == np.float64
    b, a = butter(4, 6.0 / 15.0)
    np.testing.assert_allclose(y[:, 3, 1], filtfilt(b, a, x[:, 3, 1]), atol=1e-12)


def test_removes_high_frequency_and_keeps_low():
    t = np.arange(300) / 60.0
    slow = np.sin(2 * np.pi * 1.0 * t)
    fast = 0.5 * np.sin(2 * np.pi * 20.0 * t)
    y = butterworth(slow + fast, fps=60.0)
    # Away from the ends, the 1 Hz part passes and the 20 Hz part is gone.
    inner = slice(30, -30)
    assert np.max(np.abs(y[inner] - slow[inner])) < 0.01


def test_zero_phase_on_a_ramp_step():
    x = np.concatenate([np.zeros(50), np.ones(50)])
    y = butterworth(x, fps=30.0)
    # Symmetric about the step: no lag either way.
    np.testing.assert_allclose(y[:50], 1.0 - y[50:][::-1], atol=1e-9)


def test_nans_are_bridged_and_kept():
    t = np.arange(100) / 30.0
    x = np.stack([np.sin(t), np.cos(t)], axis=1)
    x_gap = x.copy()
    x_gap[40:45, 0] = np.nan
    y = butterworth(x_gap, fps=30.0)
    assert np.isnan(y[40:45, 0]).all()
    assert np.isfinite(y[:40, 0]).all() and np.isfinite(y[45:, 0]).all()
    # The untouched column is exactly what it would be without the gap.
    np.testing.assert_allclose(y[:, 1], butterworth(x[:, 1], fps=30.0))
    # A smooth series with a short gap stays close to the clean result around it.
    clean = butterworth(x[:, 0], fps=30.0)
    assert np.max(np.abs(y[:40, 0] - clean[:40])) < 1e-2


def test_all_nan_and_single_value_columns_pass_through():
    x = np.full((20, 2), np.nan)
    x[7, 1] = 3.0
    y = butterworth(x, fps=25.0)
    assert np.isnan(y[:, 0]).all()
    assert y[7, 1] == 3.0 and np.isnan(np.delete(y[:, 1], 7)).all()


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 16])
def test_short_sequences(n):
    x = np.linspace(0.0, 1.0, n)[:, None] * np.ones((1, 3))
    y = butterworth(x, fps=30.0)
    assert y.shape == x.shape and np.isfinite(y).all()
    if n >= 2:
        # A straight line is kept by odd-extension zero-phase filtering (filtfilt itself
        # leaves ~1e-4 at the ends, from its initial conditions); a 2-frame ramp too.
        np.testing.assert_allclose(y, x, atol=1e-3)


def test_cutoff_above_nyquist_is_identity():
    x = np.random.default_rng(1).normal(size=(30, 2))
    np.testing.assert_array_equal(butterworth(x, fps=10.0, cutoff_hz=6.0), x)


@pytest.mark.parametrize(
    "kwargs", [{"fps": 0.0}, {"fps": 30.0, "cutoff_hz": 0.0}, {"fps": 30.0, "order": 0}]
)
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        butterworth(np.zeros((10, 2)), **kwargs)
