"""Projections and residual terms against finite differences and their definitions."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.fit import projection, terms

INTR = (900.0, 880.0, 320.0, 240.0)


def _points(rng, k=7):
    return rng.normal(size=(k, 3)) * 0.3 + np.array([0.0, 0.0, 3.0])


@pytest.mark.parametrize("mode", projection.MODES)
def test_projection_jacobian_matches_finite_differences(mode):
    rng = np.random.default_rng(0)
    x = _points(rng)
    z_ref = 3.1
    p = projection.project(x, mode, INTR, z_ref)
    eps = 1e-6
    for k in range(len(x)):
        for a in range(3):
            xp = x.copy()
            xp[k, a] += eps
            num = (projection.project(xp, mode, INTR, z_ref).uv[k] - p.uv[k]) / eps
            np.testing.assert_allclose(p.d_points[k, :, a], num, rtol=1e-4, atol=1e-3)
    num_z = (projection.project(x, mode, INTR, z_ref + eps).uv - p.uv) / eps
    np.testing.assert_allclose(p.d_zref, num_z, rtol=1e-4, atol=1e-3)


def test_weak_perspective_equals_perspective_at_reference_depth():
    x = np.array([[0.2, -0.1, 2.5], [-0.3, 0.4, 2.5]])
    a = projection.perspective(x, *INTR).uv
    b = projection.weak_perspective(x, 2.5, *INTR).uv
    np.testing.assert_allclose(a, b)
    # ... and ignores depth differences inside the body, unlike perspective.
    x2 = x + np.array([0.0, 0.0, 0.5])
    np.testing.assert_allclose(projection.weak_perspective(x2, 2.5, *INTR).uv, b)
    assert not np.allclose(projection.perspective(x2, *INTR).uv, a)


def test_unknown_projection_is_refused():
    with pytest.raises(ValueError, match="unknown projection"):
        projection.project(np.zeros((1, 3)), "fisheye", INTR, 1.0)


def _linear_model(rng, k, n):
    """Points X(p) = X0 + D p with a known Jacobian D (K, 3, N)."""
    x0 = _points(rng, k)
    d = rng.normal(size=(k, 3, n)) * 0.05
    return x0, d


def _fd_check(residual_of_p, n, p0):
    res = residual_of_p(p0)
    eps = 1e-6
    num = np.stack(
        [(residual_of_p(p0 + eps * np.eye(n)[i]).r - res.r) / eps for i in range(n)], axis=1
    )
    np.testing.assert_allclose(res.jac, num, rtol=1e-4, atol=1e-4 * np.abs(num).max())


@pytest.mark.parametrize("mode", projection.MODES)
def test_keypoint_term_jacobian_and_value(mode):
    rng = np.random.default_rng(1)
    k, n = 6, 5
    x0, d = _linear_model(rng, k, n)
    det = rng.uniform(200, 400, size=(k, 2))
    conf = np.array([1.0, 0.5, 0.0, 0.9, np.nan, 0.3])
    dz = rng.normal(size=n)

    def f(p):
        x = x0 + d @ p
        pr = projection.project(x, mode, INTR, 3.0 + dz @ p)
        return terms.keypoints_2d("k", pr, d, dz, det, conf, box_px=184.0, weight=2.0)

    p0 = rng.normal(size=n) * 0.1
    _fd_check(f, n, p0)
    res = f(p0)
    assert res.r.shape == (2 * 4,)  # the zero and NaN confidences drop their rows
    pr = projection.project(x0 + d @ p0, mode, INTR, 3.0 + dz @ p0)
    c = np.nan_to_num(conf)
    expect = 2.0 * np.sum(c[:, None] * ((pr.uv - det) * 2.0) ** 2)  # 368 / 184 = 2
    assert res.value == pytest.approx(expect)


def test_pof_term_value_is_weighted_one_minus_cosine_and_jacobian():
    rng = np.random.default_rng(2)
    k, n = 5, 4
    x0, d = _linear_model(rng, k, n)
    parts = np.array([[0, 1], [1, 2], [1, 3], [3, 4]])
    target = rng.normal(size=(4, 3)) * 2.0  # not unit: the term normalises
    conf = np.array([1.0, 0.7, 0.0, 0.4])

    def f(p):
        return terms.pof("pof", x0 + d @ p, d, parts, target, conf, weight=22500.0)

    p0 = rng.normal(size=n) * 0.1
    _fd_check(f, n, p0)
    u, _ = terms.unit_directions(x0 + d @ p0, parts)
    hat = target / np.linalg.norm(target, axis=1, keepdims=True)
    expect = 22500.0 * np.sum(conf * (1.0 - np.sum(u * hat, axis=1)))
    assert f(p0).value == pytest.approx(expect)
    # Zero exactly when the model's directions equal the measured ones.
    exact = terms.pof("pof", x0, d, parts, terms.unit_directions(x0, parts)[0], conf, 1.0)
    assert exact.value == pytest.approx(0.0, abs=1e-20)


def test_prior_and_regulariser():
    rng = np.random.default_rng(3)
    x, mean = rng.normal(size=4), rng.normal(size=4)
    a = rng.normal(size=(6, 4))
    sel = np.eye(4, 7)
    res = terms.gaussian_prior("p", x, sel, mean, a, 200.0)
    assert res.value == pytest.approx(200.0 * np.sum((a @ (x - mean)) ** 2))
    assert res.jac.shape == (6, 7)
    np.testing.assert_allclose(res.jac[:, 4:], 0.0)
    reg = terms.l2("phi", x, sel, 0.01)
    assert reg.value == pytest.approx(0.01 * np.sum(x**2))


def test_upper_body_assumption_replaces_unseen_legs():
    from monocap.fit.measurements import Keypoints2D, Measurements, Orientations
    from monocap.fit.upper_body import assume_vertical_legs, is_upper_body_only

    uv = np.tile([[100.0, 100.0]], (18, 1))
    uv[[9, 10, 12, 13]] = [[90.0, 700.0], [80.0, 900.0], [110.0, 700.0], [120.0, 900.0]]
    uv[11] = [110.0, 600.0]  # the left hip below the image too
    conf = np.full(18, 0.9)
    dirs = np.tile([[1.0, 0.0, 0.0]], (17, 1))
    meas = Measurements(
        {"body": Keypoints2D(uv, conf), "L_foot": Keypoints2D(np.zeros((3, 2)), np.ones(3))},
        {"body": Orientations(dirs, np.ones(17))},
    )
    # Confident knees and ankles, but outside a 640 x 480 image: not seen.
    assert not is_upper_body_only(meas)
    assert is_upper_body_only(meas, (640, 480))
    out = assume_vertical_legs(meas, 0.5, (640, 480))
    body = out.keypoints["body"]
    np.testing.assert_allclose(body.conf[[9, 10, 11, 12, 13]], 0.0)
    assert body.conf[8] == 0.9  # the right hip is in the picture and kept
    np.testing.assert_allclose(out.keypoints["L_foot"].conf, 0.0)
    pof = out.pofs["body"]
    for p in (7, 8, 9, 10, 11):  # thighs, shins and neck -> left hip
        np.testing.assert_allclose(pof.dirs[p], [0.0, 1.0, 0.0])
        assert pof.conf[p] == 0.5
    np.testing.assert_allclose(pof.dirs[6], [1.0, 0.0, 0.0])  # neck -> right hip: detected
