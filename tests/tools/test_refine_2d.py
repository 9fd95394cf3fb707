"""tools/refine_2d.py: the detections' acceleration and the distances binned by it."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import refine_2d


def test_detection_acceleration_is_the_second_difference_norm():
    f = np.arange(6, dtype=float)
    det = np.zeros((6, 2, 2))
    det[:, 0] = np.stack([3.0 * f, -2.0 * f], axis=1)  # constant velocity: no acceleration
    det[3, 1] = (3.0, 4.0)  # one keypoint jumps 5 px at frame 3 and back
    acc = refine_2d.detection_acceleration(det)
    assert acc.shape == (6, 2)
    assert np.isnan(acc[[0, -1]]).all()
    np.testing.assert_allclose(acc[1:-1, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(acc[1:-1, 1], [0.0, 5.0, 10.0, 5.0])


def test_binned_counts_and_medians_per_bin_skipping_unscored_samples():
    acc = np.array([[1.0, 2.0, 15.0], [25.0, np.nan, 30.0]])
    fit = np.array([[1.0, 3.0, 4.0], [5.0, 6.0, np.nan]])
    refine = np.array([[2.0, 4.0, 8.0], [9.0, 1.0, 1.0]])
    rows = refine_2d.binned(fit, refine, acc, bins=(0.0, 3.0, 10.0, 20.0, np.inf))
    # 0-3: two samples; 3-10 is empty (left out); 10-20: one; 20-inf: one (30's fit is NaN,
    # the NaN acceleration counts nowhere)
    assert [(lo, hi, n) for lo, hi, n, _, _ in rows] == [
        (0.0, 3.0, 2),
        (10.0, 20.0, 1),
        (20.0, np.inf, 1),
    ]
    assert rows[0][3:] == (2.0, 3.0)
    assert rows[1][3:] == (4.0, 8.0)
    assert rows[2][3:] == (5.0, 9.0)
