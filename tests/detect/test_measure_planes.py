"""Part directions turned into the plane their 2D segment sees."""

import numpy as np

from monocap.detect.measure import onto_interpretation_planes

K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])


def _project(p: np.ndarray) -> np.ndarray:
    q = p @ K.T
    return q[:, :2] / q[:, 2:]


def _angle(a, b) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1)))


def test_exact_directions_stay_and_in_image_errors_shrink():
    rng = np.random.default_rng(0)
    start = rng.normal(size=(20, 3)) * 0.3 + np.array([0, 0, 3.0])
    end = start + rng.normal(size=(20, 3)) * 0.25
    pts = np.concatenate([start, end])
    parts = np.column_stack([np.arange(20), np.arange(20, 40)])
    truth = (end - start) / np.linalg.norm(end - start, axis=1, keepdims=True)
    xy, conf = _project(pts), np.ones(40)
    np.testing.assert_allclose(
        onto_interpretation_planes(truth, xy, conf, parts, K), truth, atol=1e-5
    )
    # 12 degrees about the optical axis: the in-image error the plane removes.
    c, s = np.cos(np.radians(12)), np.sin(np.radians(12))
    noisy = truth @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    fixed = onto_interpretation_planes(noisy, xy, conf, parts, K)
    long_ = np.linalg.norm(xy[20:] - xy[:20], axis=1) >= 4
    assert np.median(_angle(fixed, truth)[long_]) < 0.5 * np.median(_angle(noisy, truth)[long_])
    np.testing.assert_allclose(np.linalg.norm(fixed, axis=1), 1.0, atol=1e-5)


def test_unconfident_or_short_parts_are_kept():
    xy = np.array([[100.0, 100.0], [101.0, 101.0], [200.0, 100.0]])
    parts = np.array([[0, 1], [0, 2]])
    d = np.array([[0.0, 0.6, 0.8], [0.0, 1.0, 0.0]], np.float32)
    out = onto_interpretation_planes(d, xy, np.array([1.0, 1.0, 0.0]), parts, K)
    np.testing.assert_array_equal(out, d)  # short segment, and an unconfident joint
