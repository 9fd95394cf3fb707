"""Round trips of the paper's S and L maps: extract(rasterise(P)) recovers P."""

from __future__ import annotations

import numpy as np
import pytest

from monocap import pof, skeleton

SHAPE = (46, 46)


def _random_pose(rng: np.random.Generator, parts: np.ndarray, k: int) -> tuple:
    xy = rng.uniform(3.0, 42.0, size=(k, 2)).astype(np.float32)
    direction = rng.normal(size=(len(parts), 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return xy, direction.astype(np.float32)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.clip(np.sum(a * b, axis=1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


@pytest.mark.parametrize(
    ("parts", "k"),
    [
        (skeleton.BODY_PARTS, len(skeleton.BODY_KEYPOINTS)),
        (skeleton.HAND_PARTS, len(skeleton.HAND_KEYPOINTS)),
    ],
)
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_round_trip_recovers_joints_and_orientations(parts, k, dtype) -> None:
    parts = skeleton.parts_array(parts)
    rng = np.random.default_rng(7)
    for _ in range(20):
        xy, direction = _random_pose(rng, parts, k)
        conf = rng.uniform(0.3, 1.0, size=k).astype(np.float32)
        s = pof.rasterise_heatmaps(xy, conf, SHAPE).astype(dtype)
        l_maps = pof.rasterise_pofs(xy, direction, parts, SHAPE).astype(dtype)
        assert s.shape == (k, *SHAPE) and l_maps.shape == (3 * len(parts), *SHAPE)
        kp = pof.extract_keypoints(s)
        assert np.abs(kp.xy - xy).max() < 0.5
        np.testing.assert_allclose(kp.confidence, conf, atol=0.05)
        # Orientations from the extracted (not the true) joints, as the fitter will get them.
        ori = pof.extract_pofs(l_maps, kp.xy, parts)
        assert _angle_deg(ori.dirs, direction).max() < 1.0
        assert ori.conf.min() > 0.2


def test_pof_is_zero_outside_the_part_rectangle() -> None:
    parts = np.array([[0, 1]])
    xy = np.array([[10.0, 20.0], [30.0, 20.0]], dtype=np.float32)
    field = pof.rasterise_pofs(xy, np.array([[0.0, 0.0, 2.0]]), parts, SHAPE, width=1.0)
    assert field.shape == (3, *SHAPE)
    np.testing.assert_array_equal(field[:2], 0.0)
    on = field[2] > 0
    rows, cols = np.nonzero(on)
    assert set(rows.tolist()) == {19, 20, 21}
    assert cols.min() == 10 and cols.max() == 30
    np.testing.assert_allclose(field[2][on], 1.0)  # normalised to a unit vector


def test_foreshortened_part_uses_a_disc_and_still_extracts() -> None:
    parts = np.array([[0, 1]])
    xy = np.array([[20.0, 20.0], [20.3, 20.2]], dtype=np.float32)
    d = np.array([[0.05, 0.03, -0.99]])
    field = pof.rasterise_pofs(xy, d, parts, SHAPE)
    assert (np.abs(field).sum(axis=0) > 0).sum() >= 1
    ori = pof.extract_pofs(field, xy, parts)
    assert _angle_deg(ori.dirs, d / np.linalg.norm(d)).max() < 1.0


def test_missing_inputs_give_empty_channels_and_nan_keypoints() -> None:
    xy = np.array([[5.0, 5.0], [np.nan, np.nan]], dtype=np.float32)
    s = pof.rasterise_heatmaps(xy, np.array([1.0, 1.0]), SHAPE)
    assert s[1].max() == 0.0
    kp = pof.extract_keypoints(s)
    assert np.isnan(kp.xy[1]).all() and kp.confidence[1] == 0.0
    ori = pof.extract_pofs(np.zeros((3, *SHAPE)), kp.xy, np.array([[0, 1]]))
    assert ori.conf[0] == 0.0 and not ori.dirs.any()


def test_invalid_part_is_not_drawn() -> None:
    parts = np.array([[0, 1], [1, 2]])
    xy = np.array([[5.0, 5.0], [20.0, 5.0], [20.0, 30.0]], dtype=np.float32)
    d = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    field = pof.rasterise_pofs(xy, d, parts, SHAPE, valid=np.array([True, False]))
    assert field[:3].any() and not field[3:].any()


def test_part_regions_match_the_definition_everywhere() -> None:
    rng = np.random.default_rng(11)
    ys, xs = np.mgrid[0:46, 0:46].astype(np.float64)
    for _ in range(30):
        ab = rng.uniform(-5, 50, size=(2, 2))
        width = float(rng.uniform(0.5, 3.0))
        mask = pof.part_regions(ab, np.array([[0, 1]]), SHAPE, width)[0]
        d = ab[1] - ab[0]
        length = np.hypot(*d)
        if length < width:
            mid = ab.mean(0)
            want = (xs - mid[0]) ** 2 + (ys - mid[1]) ** 2 <= width**2
        else:
            v = d / length
            along = v[0] * (xs - ab[0, 0]) + v[1] * (ys - ab[0, 1])
            across = np.abs(-v[1] * (xs - ab[0, 0]) + v[0] * (ys - ab[0, 1]))
            want = (along >= 0) & (along <= length) & (across <= width)
        # float32 inside the function: only pixels within rounding of the edge may differ.
        assert (mask != want).sum() <= 2
