"""tools/detector_keypoints.py and tools/depth_diagnosis.py: their cores recover known answers,
and learning refuses renders of a subject outside the training split."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))

import depth_diagnosis  # noqa: E402
import detector_keypoints  # noqa: E402

CAM = (1000.0, 990.0, 640.0, 360.0)


def _project(p: np.ndarray) -> np.ndarray:
    fx, fy, cx, cy = CAM
    return np.stack([fx * p[:, 0] / p[:, 2] + cx, fy * p[:, 1] / p[:, 2] + cy], axis=1)


def test_depth_from_points_recovers_the_translation():
    rng = np.random.default_rng(0)
    points = rng.normal(scale=0.4, size=(24, 3))
    t = np.array([0.3, -0.2, 4.5])
    uv = _project(points + t)
    got = depth_diagnosis.depth_from_points(points, uv, np.ones(24), CAM)
    np.testing.assert_allclose(got, t, atol=1e-9)
    # A keypoint with no weight does not move it, however far off it is.
    uv[3] += 500.0
    conf = np.ones(24)
    conf[3] = 0.0
    np.testing.assert_allclose(depth_diagnosis.depth_from_points(points, uv, conf, CAM), t)


def test_solve_recovers_a_convex_combination_of_the_basis():
    rng = np.random.default_rng(1)
    n_basis, truth = 5, np.array([0.2, 0.0, 0.5, 0.3, 0.0])
    rows = []
    for _ in range(400):
        # Linearised errors of each basis point (2, B) in pixels; the detection is the point
        # ``truth`` weights, so the error of that combination is zero.
        e = rng.normal(scale=20.0, size=(2, n_basis))
        e -= (e @ truth)[:, None]
        rows.append((e, 1.0, 300.0))
    a, before, after = detector_keypoints.solve(rows, n_basis)
    assert a.min() >= 0 and abs(a.sum() - 1) < 1e-9
    np.testing.assert_allclose(a, truth, atol=0.01)
    assert after < 0.1 * before


def test_learn_refuses_renders_of_a_validation_subject(tmp_path):
    seq = tmp_path / "renders" / "0000-walk"
    (seq / "clip").mkdir(parents=True)
    (seq / "work" / "detect").mkdir(parents=True)
    np.savez(seq / "clip" / "gt.npz", motion=np.array("cmu:113_08"))
    np.savez(seq / "work" / "detect" / "000000.npz", body_xy=np.zeros((18, 2)))
    (seq / "done").write_text(json.dumps({}))
    out = tmp_path / "out.npz"
    with pytest.raises(SystemExit, match="not a TRAIN subject"):
        detector_keypoints.main(["learn", str(tmp_path / "renders"), "--out", str(out)])
    assert not out.exists()
