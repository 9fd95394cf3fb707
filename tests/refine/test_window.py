"""The sequence smoother's pieces: manifold acceleration, hold-and-ease smoothing, the
banded normal equations."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from monocap.refine import so3
from monocap.refine.smooth import smooth_channels
from monocap.refine.window import Blocks


def test_exp_log_round_trip_including_pi():
    rng = np.random.default_rng(0)
    w = rng.normal(0, 1.2, (60, 3))
    w[0] = [0, 0, np.pi - 1e-6]
    w[1] = [1e-10, 0, 0]
    np.testing.assert_allclose(so3.exp(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-12)
    r = so3.exp(w)
    np.testing.assert_allclose(so3.exp(so3.log(r)), r, atol=1e-9)


def test_accel_is_zero_at_constant_angular_velocity_through_pi():
    axis = np.array([0.3, 0.9, 0.3]) / np.linalg.norm([0.3, 0.9, 0.3])
    angles = np.linspace(2.5, 4.0, 8)  # passes pi: axis-angle vectors jump there
    rot = Rotation.from_rotvec(angles[:, None] * axis)
    theta = rot.as_rotvec()[:, None, :]
    a = so3.accel(theta)[0]
    assert np.abs(a).max() < 1e-9
    assert np.abs(np.diff(theta, 2, axis=0)).max() > 1.0  # the naive difference jumps


def test_accel_jacobians_match_finite_differences():
    rng = np.random.default_rng(1)
    theta = rng.normal(0, 1.0, (5, 3, 3))
    a, d_prev, d_mid, d_next = so3.accel(theta)
    eps = 1e-6
    for m in range(1, 4):
        for which, d in ((-1, d_prev), (0, d_mid), (1, d_next)):
            num = np.zeros((3, 3, 3))
            for c in range(3):
                t2 = theta.copy()
                t2[m + which, :, c] += eps
                num[:, :, c] = (so3.accel(t2)[0][m - 1] - a[m - 1]) / eps
            np.testing.assert_allclose(num, d[m - 1], atol=2e-5)


def test_lost_part_holds_and_eases_instead_of_snapping():
    y = np.full((30, 2), 0.6)
    conf = np.ones(30)
    y[10:16] = 0.0  # the fit's value while a hand covers the face
    conf[10:16] = 0.0
    y[24:] = 0.0  # lost until the end
    conf[24:] = 0.0
    out = smooth_channels(y, conf, 2.0, 20.0)
    assert out[10:16].min() > 0.55  # bridged, not dropped to zero
    assert out[24:].min() > 0.5 and np.all(np.diff(out[24:, 0]) <= 1e-12)  # holds, eases
    assert np.abs(np.diff(out[:, 0])).max() < 0.01


def test_smoothing_does_not_cross_a_cut():
    y = np.concatenate([np.zeros(10), np.ones(10)])[:, None]
    joined = np.ones(19, bool)
    joined[9] = False
    out = smooth_channels(y, np.ones(20), 2.0, 20.0, joined=joined)
    np.testing.assert_allclose(out[:, 0], y[:, 0], atol=2e-3)


def test_banded_blocks_solve_the_normal_equations():
    rng = np.random.default_rng(2)
    n_f, p = 6, 4
    blocks = Blocks(n_f, p)
    rows = []
    for f in range(n_f):  # per-frame rows
        j = rng.normal(size=(5, p))
        r = rng.normal(size=5)
        blocks.add((f,), r, [j])
        full = np.zeros((5, n_f * p))
        full[:, f * p : (f + 1) * p] = j
        rows.append((full, r))
    for m in range(1, n_f - 1):  # rows over three frames
        js = [rng.normal(size=(3, p)) for _ in range(3)]
        r = rng.normal(size=3)
        blocks.add((m - 1, m, m + 1), r, js)
        full = np.zeros((3, n_f * p))
        for k in range(3):
            full[:, (m - 1 + k) * p : (m + k) * p] = js[k]
        rows.append((full, r))
    jac = np.concatenate([a for a, _ in rows])
    res = np.concatenate([b for _, b in rows])
    lam = 0.1
    h = jac.T @ jac
    expect = -np.linalg.solve(h + lam * np.diag(np.diag(h)) + 1e-9 * np.eye(len(h)), jac.T @ res)
    np.testing.assert_allclose(blocks.solve(lam).reshape(-1), expect, rtol=1e-6, atol=1e-9)
    assert blocks.cost == pytest.approx(0.5 * res @ res)


def _frame_at(t, box_px=300.0):
    from types import SimpleNamespace

    return SimpleNamespace(
        fit=SimpleNamespace(t=np.asarray(t, float)),
        problem=SimpleNamespace(intrinsics=(1000.0, 1000.0, 320.0, 240.0), box_px=box_px),
    )


def test_a_person_switch_is_a_jump_of_the_projected_root_by_half_a_body_box():
    from monocap.refine.stage import switched

    a = _frame_at([0.0, 0.0, 4.0])
    # 0.1 m at 4 m is 25 px: a fast step, the same person.
    assert not switched(a, _frame_at([0.1, 0.0, 4.0]), 0.5)
    # 1 m sideways is 250 px, most of a 300 px body box in one frame: another person.
    assert switched(a, _frame_at([1.0, 0.0, 4.0]), 0.5)
    # A depth change alone moves nothing in the image.
    assert not switched(a, _frame_at([0.0, 0.0, 5.0]), 0.5)
    assert switched(a, _frame_at([0.0, 0.0, -1.0]), 0.5)  # behind the camera: no join
