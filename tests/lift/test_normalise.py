"""The lifter's pre- and post-processing (pure functions of monocap.lift.normalise)."""

from __future__ import annotations

import numpy as np

from monocap.lift import normalise as nz


def _person(rng: np.random.Generator, t: int = 5) -> np.ndarray:
    """A loose (T, K, 3) cloud of keypoints about 1.7 m tall, 4 m in front of the camera."""
    base = rng.normal(0, 1, (nz.N_KEYPOINTS, 3)) * [0.25, 0.5, 0.15]
    base[:, 1] = np.linspace(-0.85, 0.85, nz.N_KEYPOINTS)
    drift = np.linspace(0, 0.05, t)[:, None, None]
    return base[None] + drift + np.array([0.6, -0.2, 4.0])


def _project(points: np.ndarray, intr: tuple[float, float, float, float]) -> np.ndarray:
    fx, fy, cx, cy = intr
    return np.stack(
        [fx * points[..., 0] / points[..., 2] + cx, fy * points[..., 1] / points[..., 2] + cy],
        -1,
    )


def test_look_rotation_turns_rays_onto_the_axis():
    rng = np.random.default_rng(0)
    rays = np.concatenate([rng.normal(0, 0.5, (20, 2)), np.ones((20, 1))], axis=1)
    rot = nz.look_rotation(rays)
    np.testing.assert_allclose(
        rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    turned = np.einsum("nab,nb->na", rot, rays / np.linalg.norm(rays, axis=1, keepdims=True))
    np.testing.assert_allclose(turned, np.tile([0.0, 0.0, 1.0], (20, 1)), atol=1e-12)
    np.testing.assert_allclose(nz.look_rotation(np.array([0.0, 0.0, 2.0])), np.eye(3))


def test_normalise_boxes_the_centre_frame_and_masks_missing_points():
    rng = np.random.default_rng(1)
    intr = (500.0, 500.0, 320.0, 180.0)
    pts = _person(rng)
    uv = _project(pts, intr)
    conf = np.ones(uv.shape[:2])
    uv[0, 3] = np.nan
    conf[2, 5] = 0.1  # below MIN_CONF: missing
    window, log_scale, rot, ok = nz.normalise(uv, conf, np.asarray(intr))
    assert window.shape == (5, nz.N_KEYPOINTS, 3) and window.dtype == np.float32
    assert log_scale.shape == (1,) and bool(ok)
    np.testing.assert_array_equal(window[0, 3], 0.0)
    np.testing.assert_array_equal(window[2, 5], 0.0)
    mid = window[2][window[2, :, 2] > 0, :2]
    side = (mid.max(axis=0) - mid.min(axis=0)).max()
    assert abs(side - 1.0) < 1e-5
    assert np.all(np.abs(0.5 * (mid.max(axis=0) + mid.min(axis=0))) < 0.05)
    # The virtual camera looks at the person: its axis is the centre ray.
    axis = rot[2]
    centre = pts[2].mean(axis=0)
    assert np.degrees(np.arccos(axis @ centre / np.linalg.norm(centre))) < 5.0


def test_normalise_is_independent_of_resolution_and_batches():
    rng = np.random.default_rng(2)
    pts = _person(rng)
    small = (400.0, 400.0, 320.0, 180.0)
    big = (800.0, 800.0, 640.0, 360.0)
    a = nz.normalise(_project(pts, small), np.ones((5, nz.N_KEYPOINTS)), np.asarray(small))
    b = nz.normalise(_project(pts, big), np.ones((5, nz.N_KEYPOINTS)), np.asarray(big))
    np.testing.assert_allclose(a[0], b[0], atol=1e-5)
    np.testing.assert_allclose(a[1], b[1], atol=1e-5)
    both = nz.normalise(
        np.stack([_project(pts, small), _project(pts, big)]),
        np.ones((2, 5, nz.N_KEYPOINTS)),
        np.stack([small, big]),
    )
    np.testing.assert_allclose(both[0][0], a[0], atol=1e-6)
    np.testing.assert_allclose(both[0][1], b[0], atol=1e-5)


def test_empty_window_is_not_ok_and_directions_round_trip():
    window, log_scale, rot, ok = nz.normalise(
        np.full((3, nz.N_KEYPOINTS, 2), np.nan), np.zeros((3, nz.N_KEYPOINTS)), np.ones(4)
    )
    assert not bool(ok) and not window.any()
    rng = np.random.default_rng(3)
    r = nz.look_rotation(np.array([0.3, -0.2, 1.0]))
    v = rng.normal(size=(4, 3))
    np.testing.assert_allclose(nz.to_camera(r, v @ r.T), v, atol=1e-12)


def test_keypoint_tables():
    assert nz.N_KEYPOINTS == 24 and nz.N_PARTS == 17
    assert nz.KEYPOINT_NAMES[nz.MIRROR[nz.KEYPOINT_NAMES.index("L_heel")]] == "R_heel"
    np.testing.assert_array_equal(nz.MIRROR[nz.MIRROR], np.arange(nz.N_KEYPOINTS))
    uv, conf = nz.stack_keypoints(
        np.zeros((18, 2)), np.ones(18), np.ones((2, 3, 2)), np.full((2, 3), 0.5)
    )
    assert uv.shape == (24, 2) and conf.shape == (24,) and conf[18] == 0.5
    pts = np.zeros((24, 3))
    pts[2] = [0.0, 0.0, 2.0]  # R_shoulder: part (neck, R_shoulder) points along +z
    assert np.allclose(nz.part_directions(pts)[0], [0, 0, 1])
    assert np.allclose(nz.root_relative(pts)[8], 0.0)
