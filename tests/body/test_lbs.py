import numpy as np
import pytest

from monocap.body import lbs


def test_rodrigues_is_rotation_and_round_trips():
    rng = np.random.default_rng(1)
    theta = rng.normal(size=(200, 3))
    theta *= (rng.random(200) * 3.0 / np.linalg.norm(theta, axis=1))[:, None]  # angles < 3 rad
    theta[:3] = [[0, 0, 0], [1e-7, 0, 0], [0, 2e-5, -1e-5]]
    rot = lbs.rodrigues(theta)
    assert np.allclose(rot @ np.swapaxes(rot, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    assert np.allclose(lbs.rotation_log(rot), theta, atol=1e-9)


def test_rotation_log_near_pi():
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for angle in (np.pi - 1e-4, np.pi):
        rot = lbs.rodrigues((axis * angle)[None])
        back = lbs.rotation_log(rot)[0]
        assert np.allclose(lbs.rodrigues(back[None]), rot, atol=1e-7)


def test_rodrigues_matches_axis_rotation():
    rot = lbs.rodrigues(np.array([[0.0, 0.0, np.pi / 2]]))[0]
    assert np.allclose(rot @ [1.0, 0, 0], [0, 1.0, 0])


@pytest.mark.parametrize("scale", [1e-6, 0.3, 2.5])
def test_left_jacobian_matches_finite_differences(scale):
    rng = np.random.default_rng(2)
    theta = rng.normal(size=3)
    theta *= scale / np.linalg.norm(theta)
    rot = lbs.rodrigues(theta[None])[0]
    jl = lbs.left_jacobian(theta[None])[0]
    h = 1e-6
    for e in range(3):
        d = np.zeros(3)
        d[e] = h
        num = (lbs.rodrigues((theta + d)[None])[0] - lbs.rodrigues((theta - d)[None])[0]) / (2 * h)
        assert np.allclose(num, lbs.skew(jl[:, e][None])[0] @ rot, atol=1e-8)


def test_skew_is_cross_product():
    a, b = np.array([[1.0, 2.0, 3.0]]), np.array([-0.5, 0.2, 4.0])
    assert np.allclose(lbs.skew(a)[0] @ b, np.cross(a[0], b))


def test_kinematic_levels_rejects_unordered():
    with pytest.raises(ValueError):
        lbs.kinematic_levels(np.array([-1, 2, 0]))


def test_subtree_matrix():
    sub = lbs.subtree_matrix(np.array([-1, 0, 1, 0]))
    assert sub[0].all() and sub[1].tolist() == [False, True, True, False]
    assert sub[3].tolist() == [False, False, False, True]


def test_rotations_and_left_jacobians_are_the_separate_ones_exactly():
    rng = np.random.default_rng(3)
    theta = rng.normal(size=(60, 3))
    theta[:5] *= 1e-6  # the series branch near zero
    rows = np.array([7, 0, 3, 59, 3])
    rot, jl = lbs.rotations_and_left_jacobians(theta, rows)
    assert rot.tobytes() == lbs.rodrigues(theta).tobytes()
    assert jl.tobytes() == lbs.left_jacobian(theta[rows]).tobytes()


def test_forward_kinematics_composes_down_the_tree():
    rng = np.random.default_rng(4)
    parents = np.array([-1, 0, 1, 2, 3, 4, 5, 6, 7, 1, 9, -1, 11])
    rot = lbs.rodrigues(rng.normal(size=(len(parents), 3)))
    heads = rng.normal(size=(len(parents), 3))
    t = np.array([0.1, -0.2, 3.0])
    G, w = lbs.forward_kinematics(rot, t, heads, parents)
    for j, p in enumerate(parents):  # the definition, joint by joint
        want_G = rot[j] if p < 0 else G[p] @ rot[j]
        want_w = heads[j] + t if p < 0 else w[p] + G[p] @ (heads[j] - heads[p])
        assert np.allclose(G[j], want_G, atol=1e-12) and np.allclose(w[j], want_w, atol=1e-12)
    # A kept schedule gives the same bytes.
    G2, w2 = lbs.forward_kinematics(rot, t, heads, parents, lbs.doubling_rounds(parents))
    assert G2.tobytes() == G.tobytes() and w2.tobytes() == w.tobytes()
