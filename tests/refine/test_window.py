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


@pytest.fixture(scope="module")
def small_window():
    """A 5-frame window on the default model: noisy synthetic measurements (hands and face
    included), a pair term between every two frames, all frames free."""
    from monocap.body import BodyParams, load_body_model
    from monocap.body.keypoints import JacobianPlan, vertex_point_set
    from monocap.fit.model import KeypointModel
    from monocap.fit.objective import build_problem
    from monocap.fit.synthetic import synthetic_measurements
    from monocap.refine.pairs import PairFlow
    from monocap.refine.window import WindowProblem, linearise_vertices

    model = load_body_model()
    km = KeypointModel(model)
    layout = km.layout(("body",), translation=True)
    cam = (900.0, 900.0, 320.0, 240.0)
    rng = np.random.default_rng(3)
    ids = np.arange(0, model.n_vertices, 97)[:40]
    plan = JacobianPlan.build(model, vertex_point_set(model, ids), layout)
    joints = list(layout.joints)
    base, problems, lins = [], [], []
    for f in range(5):
        p = BodyParams.zeros(model)
        theta = p.theta.copy()
        theta[joints] += rng.normal(0, 0.15, (len(joints), 3))
        truth = p.replace(theta=theta, t=np.array([0.02 * f, 0.1, 3.0]))
        meas = synthetic_measurements(km, truth, cam, rng, noise_px=3.0, noise_deg=8.0)
        problems.append(build_problem(meas, cam, model.prior, (640, 480)))
        jitter = theta.copy()
        jitter[joints] += rng.normal(0, 0.05, (len(joints), 3))
        base.append(truth.replace(theta=jitter, t=truth.t + rng.normal(0, 0.02, 3)))
        lins.append(linearise_vertices(km, layout, plan, base[-1], cam))
    pairs = [
        PairFlow(np.arange(len(ids)), rng.normal(0, 4.0, (len(ids), 2)), True, False, 2.0, 0.1)
        for _ in range(4)
    ]
    wp = WindowProblem(
        base=base,
        problems=problems,
        pairs=pairs,
        vertices=lins,
        joined=np.ones(4, bool),
        solve=np.ones(5, bool),
        fps=24.0,
        anchors=[km.keypoints(b)[km.slices["body"]] + 0.01 for b in base],
    )
    return km, layout, wp


OFF = {
    "keypoints": 0.0,
    "pof": 0.0,
    "prior": 0.0,
    "root": 0.0,
    "tex": 0.0,
    "accel_rot": 0.0,
    "accel_root": 0.0,
}
ONE_TERM = {
    "keypoints": {"keypoints": 1.0},
    "pof": {"pof": 7500.0},
    "prior": {"prior": 100.0},
    "root": {"root": 0.05},
    "joints3d": {"joints3d": 0.5},
    "tex": {"tex": 18.0},
    "accel": {"accel_rot": 6e5, "accel_root": 90.0},
    "accel_points": {"accel_points": 30.0},
    "accel_points_robust": {"accel_points": 30.0, "accel_points_robust_cm": 0.5},
    "hand_2d": {"keypoints_hand": 1.0},
    "face_2d": {"keypoints_face": 1.0},
    "hand_pof": {"pof_hand": 2500.0},
    # pseudo-Huber 2D, each pair at the scale of its own group's weight
    "keypoints_robust": {"keypoints": 1.0, "keypoints_hand": 4.0, "robust_px": 2.0},
}


@pytest.mark.parametrize("term", sorted(ONE_TERM))
def test_window_gradient_matches_finite_differences_of_its_cost(small_window, term):
    """Each term alone (robust ones through IRLS): the normal equations' gradient g = J^T r
    is the derivative of the cost the solver compares."""
    from monocap.refine.window import WindowSolver, WindowWeights

    km, layout, wp = small_window
    solver = WindowSolver(km, layout, WindowWeights(**{**OFF, **ONE_TERM[term]}))
    x = np.stack([layout.pack(b) for b in wp.base])
    x = x + np.random.default_rng(4).normal(0, 0.01, x.shape)
    at = solver.evaluate(wp, x)
    assert at.cost > 0
    rng = np.random.default_rng(5)
    for _ in range(4):
        d = rng.normal(size=x.shape)
        eps = 1e-6
        num = (solver.evaluate(wp, x + eps * d).cost - solver.evaluate(wp, x - eps * d).cost) / (
            2 * eps
        )
        assert num == pytest.approx(float((at.g * d).sum()), rel=1e-4, abs=1e-8)


def _h_times(blocks, d):
    """H d for the banded blocks (H symmetric: block (f, f+k) and its transpose)."""
    out = np.zeros_like(d)
    n_f = d.shape[0]
    for f in range(n_f):
        for k in range(3):
            if f + k >= n_f:
                continue
            out[f] += blocks.h[f, k] @ d[f + k]
            if k:
                out[f + k] += blocks.h[f, k].T @ d[f]
    return out


@pytest.mark.parametrize("term", ["accel", "tex"])
def test_normal_equations_are_the_hessian_where_it_is_gauss_newtons(small_window, term):
    """H = J^T J equals the cost's Hessian where the residuals vanish (the accel term at a
    constant velocity) or are affine (the tex term, its robust scale out of reach): the
    block-diagonal shortcut of the accel term and the tex term's precomputed pieces build
    the same normal equations as the dense Jacobians."""
    import dataclasses

    from monocap.refine.window import WindowSolver, WindowWeights

    km, layout, wp = small_window
    off = {**OFF, "keypoints_hand": 0.0, "keypoints_face": 0.0, "pof_hand": 0.0}
    off.update(accel_points=0.0, joints3d=0.0)
    if term == "accel":
        weights = WindowWeights(**{**off, "accel_rot": 6e5, "accel_root": 90.0})
        theta = wp.base[0].theta
        t = [np.array([0.03 * f, 0.1, 3.0]) for f in range(len(wp.base))]
        base = [b.replace(theta=theta, t=tf) for b, tf in zip(wp.base, t, strict=True)]
        wp = dataclasses.replace(wp, base=base)
    else:
        weights = WindowWeights(**{**off, "tex": 18.0, "tex_robust_px": 1e9})
    solver = WindowSolver(km, layout, weights)
    x = np.stack([layout.pack(b) for b in wp.base])
    if term == "tex":
        x = x + np.random.default_rng(6).normal(0, 0.01, x.shape)
    at = solver.evaluate(wp, x)
    if term == "accel":
        assert at.cost == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(7)
    for _ in range(3):
        d = rng.normal(size=x.shape)
        eps = 1e-6
        num = (solver.evaluate(wp, x + eps * d).g - solver.evaluate(wp, x - eps * d).g) / (2 * eps)
        want = _h_times(at, d)
        assert np.abs(num - want).max() <= 1e-4 * np.abs(want).max()
