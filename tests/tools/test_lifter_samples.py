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


def _packed(tmp_path: Path, lengths=(5, 7)) -> tuple[Path, dict]:
    """A packed file of real detections (tools/lifter_detected.py's layout) whose detections
    are the exact projections of the truth: people 3-5 m in front of two cameras."""
    rng = np.random.default_rng(4)
    f = sum(lengths)
    truth = rng.normal(0, 0.4, (f, nz.N_KEYPOINTS, 3)) + [0.3, -0.2, 4.0]
    intr = np.array([[800.0, 810.0, 320.0, 180.0], [1000.0, 1000.0, 640.0, 360.0]])
    seq = np.repeat(np.arange(len(lengths)), lengths)
    uv = truth[..., :2] / truth[..., 2:] * intr[seq, None, :2] + intr[seq, None, 2:]
    arrays = {
        "uv": uv.astype(np.float32),
        "conf": np.ones((f, nz.N_KEYPOINTS), np.float32),
        "truth": truth.astype(np.float32),
        "intrinsics": intr,
        "starts": np.concatenate([[0], np.cumsum(lengths)]),
        "labels": np.array(["a", "b"]),
    }
    path = tmp_path / "detected.npz"
    np.savez(path, **arrays)
    return path, arrays


def test_detected_windows_are_the_runtime_normalisation(tmp_path):
    path, a = _packed(tmp_path)
    det = ls.Detected(path)
    centre = np.array([0, 4, 5, 11])
    b = det.batch(None, 0, 9, centre=centre)
    seq = np.array([0, 0, 1, 1])
    idx = centre[:, None] + nz.window_offsets(9)
    inside = (idx >= a["starts"][seq, None]) & (idx < a["starts"][seq + 1, None])
    idx = np.clip(idx, a["starts"][seq, None], a["starts"][seq + 1, None] - 1)
    conf = np.where(inside[..., None], a["conf"][idx], 0.0)
    want, log_scale, rot, ok = nz.normalise(a["uv"][idx], conf, a["intrinsics"][seq])
    np.testing.assert_allclose(b["window"], want, atol=2e-5)
    np.testing.assert_allclose(b["log_scale"], log_scale, atol=2e-5)
    assert ok.all() and b["ok"].all()
    # Frames beyond the sequence are masked (the first window starts at its first frame).
    assert (b["window"][0, :4] == 0).all() and (b["window"][0, 4:, :, 2] > 0).all()
    target = np.einsum("nab,nkb->nka", rot, a["truth"][centre])
    np.testing.assert_allclose(b["dirs"], nz.part_directions(target), atol=1e-5)
    np.testing.assert_allclose(b["keypoints"], nz.root_relative(target), atol=1e-5)


def test_mirror_and_roll_keep_detections_on_the_truth(tmp_path):
    _, a = _packed(tmp_path)
    truth = a["truth"].astype(np.float64)[:4]
    xy = np.repeat((truth[..., :2] / truth[..., 2:])[:, None], 3, axis=1)  # (n, T, K, 2)
    conf = np.ones(xy.shape[:3]) * np.linspace(0.3, 1.0, nz.N_KEYPOINTS)
    mirror = np.array([False, True, False, True])
    roll = np.radians([0.0, 0.0, 7.0, -5.0])
    xy2, conf2, truth2 = ls.mirror_roll(xy, conf, truth, mirror, roll)
    np.testing.assert_allclose(xy2[:, 1], truth2[..., :2] / truth2[..., 2:], atol=1e-12)
    np.testing.assert_allclose(xy2[0], xy[0])
    # A mirror image swaps the sides: left keypoint k carries what was right MIRROR[k].
    np.testing.assert_allclose(conf2[1], conf[1][:, nz.MIRROR])
    assert np.allclose(truth2[1, :, 0], -truth[1, nz.MIRROR, 0])
    # Rigid: every point keeps its distance from the camera (up to the sides' swap).
    dist = np.sort(np.linalg.norm(truth, axis=-1), axis=1)
    np.testing.assert_allclose(np.sort(np.linalg.norm(truth2, axis=-1), axis=1), dist)
