"""tools/lifter_data.py: the lifter's training poses come from the project's LM retarget
(key frames, corrections interpolated between them) on a CMU-like clip made here."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
sys.path.insert(0, str(REPO / "tests" / "mocap"))

import lifter_data as ld  # noqa: E402
from cmu_fake import walking_clip  # noqa: E402

from monocap.body import lbs, load_body_model, point_set  # noqa: E402
from monocap.mocap import retarget as rt  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return load_body_model()


@pytest.fixture(scope="module")
def walk(model):
    clip = walking_clip(13)
    return clip, rt.retarget_clip(model, clip)


def test_transfer_local_is_the_lms_start_on_every_frame(model, walk):
    clip, _ = walk
    prob = rt.build_problem(model, clip)
    targets = rt.clip_targets(prob, clip, np.arange(len(clip.positions)))
    local = ld.transfer_local(model, prob.ori_init, np.stack([t.rotations for t in targets]))
    for f in (0, 7):
        want = lbs.rodrigues(rt.initial_theta(model, prob, targets[f]))
        assert np.allclose(local[f], want, atol=1e-9)


def test_key_frames_include_the_last():
    assert ld.key_frames(10, 4).tolist() == [0, 4, 8, 9]
    assert ld.key_frames(9, 4).tolist() == [0, 4, 8]
    assert ld.key_frames(1, 8).tolist() == [0]


def test_interpolated_corrections_are_exact_at_keys_and_geodesic_between():
    rng = np.random.default_rng(0)
    local = lbs.rodrigues(rng.normal(0, 0.5, (9 * 2, 3))).reshape(9, 2, 3, 3)
    keys = np.array([0, 4, 8])
    corr = rng.normal(0, 0.3, (3, 2, 3))
    theta = ld.interpolate_theta(local, keys, corr)
    got = lbs.rodrigues(theta.reshape(-1, 3)).reshape(9, 2, 3, 3)
    c = lbs.rodrigues(corr.reshape(-1, 3)).reshape(3, 2, 3, 3)
    for i, k in enumerate(keys):
        assert np.allclose(got[k], local[k] @ c[i], atol=1e-9)
    # Halfway between two keys the correction is halfway along the geodesic.
    half = np.linalg.inv(local[2]) @ got[2]
    step = lbs.rotation_log(np.swapaxes(c[0], -1, -2) @ c[1])
    assert np.allclose(half, c[0] @ lbs.rodrigues(0.5 * step), atol=1e-9)


def test_pieces_of_drops_bad_frames_and_short_runs():
    bad = np.zeros(40, bool)
    bad[[10, 30]] = True
    assert ld.pieces_of(bad, min_len=10) == [(0, 10), (11, 30)]
    assert ld.pieces_of(np.ones(5, bool)) == []


def test_retarget_take_at_keys_matches_the_full_retarget(model, walk):
    clip, rc = walk
    pts = point_set(model, ld.GROUPS)
    want = ld.pose_points(model, pts, rc.theta, rc.phi)
    theta, trans, bad = ld.retarget_take(model, clip, rc.phi, key_step=4)
    assert theta.shape == rc.theta.shape and trans.shape == (13, 3) and not bad.any()
    got = ld.pose_points(model, pts, theta, rc.phi)
    err = np.linalg.norm(got - want, axis=-1)
    assert err[[0, 4, 8, 12]].max() < 0.005  # the keys are the LM's poses
    assert err.mean() < 0.01  # between them, the interpolated corrections
    assert np.abs(trans - rc.trans).max() < 0.02
    # The LM's start alone (the transfer) is further off: the keys' corrections count.
    prob = rt.build_problem(model, clip)
    rots = np.stack([t.rotations for t in rt.clip_targets(prob, clip, np.arange(13))])
    start = ld._log(ld.transfer_local(model, prob.ori_init, rots))
    quick = ld.pose_points(model, pts, start, rc.phi)
    assert np.linalg.norm(quick - want, axis=-1).mean() > 3 * err.mean()


def test_the_keys_are_cached_and_reused(model, walk, tmp_path):
    clip, rc = walk
    first = ld.retarget_take(model, clip, rc.phi, 6, cache=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 1
    again = ld.retarget_take(model, clip, rc.phi, 6, cache=tmp_path)
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
