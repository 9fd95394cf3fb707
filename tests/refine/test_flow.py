import cv2
import numpy as np
import pytest

from monocap.refine.flow import flow_targets, sample


def textured(h: int = 240, w: int = 320, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 255, size=(h // 8, w // 8, 3), dtype=np.uint8)
    return cv2.GaussianBlur(cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC), (5, 5), 0)


def shift(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    m = np.array([[1, 0, dx], [0, 1, dy]], np.float32)
    return cv2.warpAffine(image, m, image.shape[1::-1], borderMode=cv2.BORDER_REFLECT)


def test_sample_is_bilinear():
    field = np.arange(12, dtype=float).reshape(3, 4, 1)
    np.testing.assert_allclose(sample(field, np.array([[1.5, 0.5]]))[:, 0], [3.5])


def test_known_shift_is_recovered():
    synth = textured()
    frame = shift(synth, 2.5, -1.5)
    rendered = np.zeros(synth.shape[:2], bool)
    rendered[60:180, 80:240] = True
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(100, 220, 200), rng.uniform(80, 160, 200)])
    res = flow_targets(synth, frame, rendered, (60, 40, 200, 160), pts)
    assert res.plausible
    assert res.valid.mean() > 0.9
    err = res.targets[res.valid] - pts[res.valid] - np.array([2.5, -1.5])
    assert np.median(np.linalg.norm(err, axis=1)) < 0.2
    assert res.photometric < 10 and res.photometric_ratio < 0.2


def test_a_cut_is_implausible():
    synth = textured(seed=0)
    other = textured(seed=5)
    rendered = np.ones(synth.shape[:2], bool)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(60, 260, 300), rng.uniform(40, 200, 300)])
    res = flow_targets(synth, other, rendered, (40, 20, 240, 200), pts)
    assert res.photometric_ratio > 0.5
    assert not res.plausible


def test_empty_window_is_implausible():
    img = textured()
    res = flow_targets(img, img, np.ones(img.shape[:2], bool), (0, 0, 4, 4), np.array([[1.0, 1.0]]))
    assert not res.plausible and not res.valid.any()


@pytest.mark.parametrize("dx", [0.0, 4.0])
def test_points_outside_the_crop_are_invalid(dx):
    synth = textured()
    res = flow_targets(
        synth,
        shift(synth, dx, 0),
        np.ones(synth.shape[:2], bool),
        (100, 100, 100, 100),
        np.array([[150.0, 150.0], [20.0, 20.0]]),
    )
    assert res.valid.tolist() == [True, False]


def test_large_crops_are_scaled_and_targets_stay_in_image_pixels():
    synth = textured(h=720, w=1280)
    frame = shift(synth, 3.0, 2.0)
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(400, 800, 300), rng.uniform(150, 550, 300)])
    res = flow_targets(synth, frame, np.ones(synth.shape[:2], bool), (300, 60, 600, 600), pts)
    assert res.plausible and res.valid.mean() > 0.8
    err = res.targets[res.valid] - pts[res.valid] - np.array([3.0, 2.0])
    assert np.median(np.linalg.norm(err, axis=1)) < 0.5
