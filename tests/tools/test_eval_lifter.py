"""tools/eval_lifter.py: PA-MPJPE removes a similarity transform and nothing else."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))

import eval_lifter  # noqa: E402


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_pa_error_is_zero_for_a_similar_pose_and_mpjpe_is_not():
    rng = np.random.default_rng(0)
    truth = rng.normal(0, 0.3, (4, 24, 3))
    pred = np.stack([0.9 * t @ _rotation(rng).T + 0.05 for t in truth])
    d, pa = eval_lifter.window_errors(pred, truth)
    assert d.shape == (4, 24) and pa.shape == (4,)
    assert np.allclose(pa, 0.0, atol=1e-9)
    assert (d.mean(axis=1) > 0.05).all()


def test_pa_error_keeps_what_no_similarity_explains():
    rng = np.random.default_rng(1)
    truth = rng.normal(0, 0.3, (3, 24, 3))
    pred = truth.copy()
    pred[:, 5] += [0.2, 0.0, 0.0]  # one keypoint off by 20 cm
    d, pa = eval_lifter.window_errors(pred, truth)
    assert np.allclose(d.mean(axis=1), 0.2 / 24)
    assert (pa > 0.005).all()
    # The same wrong pose, rotated, scaled and moved: the same PA error, not the same MPJPE.
    moved = np.stack([1.2 * p @ _rotation(rng).T - 0.1 for p in pred])
    d_moved, pa_moved = eval_lifter.window_errors(moved, truth)
    assert np.allclose(pa_moved, pa)
    assert (d_moved.mean(axis=1) > 2 * d.mean(axis=1)).all()
