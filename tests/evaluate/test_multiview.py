"""Triangulation, outlier rejection and the frame-offset search on synthetic cameras."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from monocap.evaluate import multiview as mv


def ring_cameras(n: int = 4, radius: float = 3.5) -> list[mv.CalibratedCamera]:
    """``n`` portrait cameras 1.8 m high on a circle around the origin, looking at (0, 0, 1),
    world Z up, with some lens distortion."""
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n + 0.3
        centre = np.array([radius * np.cos(a), radius * np.sin(a), 1.8])
        fwd = np.array([0.0, 0.0, 1.0]) - centre
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        rot = np.stack([right, down, fwd])
        k = np.array([[1600.0, 0, 540.0], [0, 1600.0, 960.0], [0, 0, 1]])
        dist = np.array([-0.05, 0.14, 0.0005, 0.0005, 0.0])
        cams.append(mv.CalibratedCamera(f"cam{i}", k, dist, rot, -rot @ centre, (1080, 1920)))
    return cams


def walking_points(n_frames: int, n_k: int = 12, seed: int = 0) -> np.ndarray:
    """``(F, K, 3)`` world points of a body-sized cloud that moves smoothly."""
    rng = np.random.default_rng(seed)
    base = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 1.7], (n_k, 3))
    f = np.arange(n_frames)[:, None, None]
    wave = 0.15 * np.sin(0.3 * f + np.arange(n_k)[None, :, None] + np.arange(3))
    return base[None] + wave


def test_projection_matches_opencv_and_undistort_inverts_it():
    cam = ring_cameras()[0]
    pts = walking_points(1)[0]
    uv = mv.project(cam, pts)
    rvec, _ = cv2.Rodrigues(cam.R)
    ref, _ = cv2.projectPoints(pts, rvec, cam.t, cam.K, cam.dist)
    assert np.allclose(uv, ref.reshape(-1, 2))
    pin = mv.project(mv.CalibratedCamera("p", cam.K, np.zeros(5), cam.R, cam.t, cam.size), pts)
    assert np.allclose(mv.undistort(cam, uv), pin, atol=0.05)
    assert np.allclose(cam.to_world(cam.to_camera(pts)), pts)


def test_triangulation_recovers_points_and_rejects_a_wrong_view():
    cams = ring_cameras()
    truth = walking_points(5)
    xy = np.stack([mv.project(c, truth) for c in cams])  # (C, F, K, 2)
    rng = np.random.default_rng(1)
    xy = xy + rng.normal(0, 1.0, xy.shape)  # 1 px detection noise
    conf = np.ones(xy.shape[:-1])
    xy[2, 1, 3] += [80.0, -60.0]  # view 2 mistook keypoint 3 in frame 1
    conf[3, 4, 5] = 0.1  # view 3 barely saw keypoint 5 in frame 4: not used
    tri = mv.triangulate(cams, xy, conf)
    assert tri.points.shape == truth.shape
    assert np.abs(tri.points - truth).max() < 0.01  # metres
    assert not tri.views[1, 3, 2] and tri.views[1, 3].sum() == 3
    assert not tri.views[4, 5, 3]
    assert np.nanmedian(tri.error_px) < 2.0
    # two views that disagree: the point is rejected, not made up
    two = mv.triangulate(cams[:2], xy[:2], conf[:2])
    bad = xy[:2].copy()
    bad[1, 0, 0] += 200.0
    assert np.isnan(mv.triangulate(cams[:2], bad, conf[:2]).points[0, 0]).all()
    assert np.isfinite(two.points[0, 0]).all()
    # a point seen once is not triangulated
    conf1 = conf.copy()
    conf1[1:, 0, 0] = 0.0
    assert np.isnan(mv.triangulate(cams, xy, conf1).points[0, 0]).all()


def test_sync_search_finds_the_frame_offsets():
    cams = ring_cameras()
    truth = walking_points(60)
    offsets = [0, 3, -2, 5]
    xy, conf = [], []
    for c, o in zip(cams, offsets, strict=True):
        # view c's frame f shows the instant f - o, so frame f + o shows instant f
        shifted = np.roll(truth, o, axis=0)
        xy.append(mv.project(c, shifted))
        conf.append(np.ones(truth.shape[:2]))
    xy = np.stack(xy) + np.random.default_rng(2).normal(0, 1.0, (4, 60, 12, 2))
    found, err = mv.sync_offsets(cams, xy, np.stack(conf), max_offset=6)
    assert found == offsets
    assert err < 2.5


def test_crop_hypotheses_and_cameras_json(tmp_path):
    cam = ring_cameras()[0]
    hyp = mv.crop_hypotheses(cam, 1088)
    assert set(hyp) == {"right", "centre", "left", "scaled"}
    assert hyp["centre"].K[0, 2] == pytest.approx(cam.K[0, 2] - 4)
    assert hyp["scaled"].K[0, 0] == pytest.approx(cam.K[0, 0] * 1080 / 1088)
    assert set(mv.crop_hypotheses(cam, 1080)) == {"as-is"}
    data = {
        "cameras": {
            "a": {
                "K": cam.K.tolist(),
                "distortion_opencv": cam.dist.tolist(),
                "R_world_to_cam": cam.R.tolist(),
                "t_world_to_cam": cam.t.tolist(),
                "image_size": [1088, 1920],
                "video": {"width": 1080, "height": 1920},
            }
        }
    }
    path = tmp_path / "cameras.json"
    path.write_text(json.dumps(data))
    got = mv.load_cameras(path)["a"]
    assert got.size == (1080, 1920) and np.allclose(got.R, cam.R)
    path.write_text("{}")
    from monocap.errors import BadGroundTruth

    with pytest.raises(BadGroundTruth):
        mv.load_cameras(path)
