"""tools/lifter_samples.py: the detector's failure modes of the lifter's training noise (border
cuts, runs of left/right-swapped frames) do what docs/lifter.md says."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))

import lifter_samples as ls  # noqa: E402

from monocap.lift import normalise as nz  # noqa: E402


def _people(n: int, t: int) -> np.ndarray:
    """``(n, T, K, 2)`` keypoints: distinct x per keypoint, y growing down the body."""
    rng = np.random.default_rng(3)
    base = np.stack([np.linspace(-0.3, 0.3, nz.N_KEYPOINTS), rng.uniform(-0.5, 0.5, 24)], -1)
    return np.broadcast_to(base, (n, t, nz.N_KEYPOINTS, 2)).copy()


def test_border_cut_drops_points_beyond_one_line_for_the_whole_window():
    uv = _people(600, 5)
    cut = ls.border_cut(np.random.default_rng(0), uv, np.ones(600, bool))
    some = cut.any(axis=(1, 2))
    assert 0.1 < some.mean() < 0.4  # one window in six, 25 and 50 (some cut nothing)
    # The image border is fixed: every frame of a window loses the same points here.
    assert (cut == cut[:, :1]).all()
    assert not ls.border_cut(np.random.default_rng(0), uv, np.zeros(600, bool)).any()


def _noise(tmp_path: Path, failures: bool) -> ls.NoiseModel:
    row = {"error_median": 0.0, "n": 10, "dropout_visible": 0.0}
    data = {"per_keypoint": {n: row for n in nz.KEYPOINT_NAMES}, "swap": {}}
    path = tmp_path / "noise.json"
    path.write_text(json.dumps(data))
    return ls.NoiseModel(path, exact_fraction=0.0, levels=(1.0, 1.0), failures=failures)


def test_swap_runs_mirror_whole_frames(tmp_path):
    uv = _people(2000, 9)
    conf = np.ones(uv.shape[:3])
    exact = np.zeros(2000, bool)
    out, _ = _noise(tmp_path, True)._swaps(np.random.default_rng(1), uv, conf, exact)
    whole = np.all(out == uv[:, :, nz.MIRROR], axis=(2, 3))
    runs = whole.sum(axis=1) >= 2
    assert 0.04 < runs.mean() < 0.14  # one window in 12 has a run (of 1-9 frames)
    none, _ = _noise(tmp_path, False)._swaps(np.random.default_rng(1), uv, conf, exact)
    mirrored = np.all(none == uv[:, :, nz.MIRROR], axis=(2, 3)) & ~np.all(none == uv, axis=(2, 3))
    assert mirrored.mean() < 0.03  # without failures only the rare single frames
