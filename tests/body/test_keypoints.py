import numpy as np
import pytest
import scipy.sparse as sp

from monocap.body import BodyParams, effective_pose, lbs, posed_joints, rest_vertices, skin_mesh
from monocap.body.keypoints import (
    JacobianPlan,
    UnitRowSums,
    free_layout,
    point_set,
    points_and_jacobian,
    points_forward,
    vertex_point_set,
)


def random_params(model, seed=3, scale=0.6):
    rng = np.random.default_rng(seed)
    return BodyParams(
        theta=rng.normal(size=(model.n_joints, 3)) * scale,
        t=rng.normal(size=3),
        phi=rng.normal(size=model.n_shape),
        sigma=rng.normal(size=model.n_expr),
    )


def test_zero_pose_is_template(model):
    params = BodyParams.zeros(model)
    assert np.allclose(skin_mesh(model, params), model.template)
    shifted = params.replace(t=np.array([0.1, -0.2, 3.0]))
    assert np.allclose(skin_mesh(model, shifted), model.template + [0.1, -0.2, 3.0])
    assert np.allclose(posed_joints(model, params), model.joints_template)


def test_shape_and_expression_move_rest_mesh(model):
    params = random_params(model).replace(theta=np.zeros((model.n_joints, 3)), t=np.zeros(3))
    verts = skin_mesh(model, params)
    assert np.allclose(verts, rest_vertices(model, params.phi, params.sigma))
    moved = np.zeros(model.n_vertices, bool)
    moved[model.expr_vertices] = True
    no_expr = rest_vertices(model, params.phi)
    assert np.allclose(verts[~moved], no_expr[~moved])
    assert not np.allclose(verts[moved], no_expr[moved])


def test_vertex_points_match_full_skinning(model):
    params = random_params(model)
    idx = np.array([0, 4, 11, 25, 79])
    pts = points_forward(model, params, vertex_point_set(model, idx))
    assert np.allclose(pts, skin_mesh(model, params)[idx], atol=1e-12)


def test_keypoints_are_their_linear_combinations(model):
    params = random_params(model, seed=5)
    verts, joints = skin_mesh(model, params), posed_joints(model, params)
    kp = model.keypoints["body"]
    expect = np.zeros((len(kp.names), 3))
    np.add.at(expect, kp.vertex_kp, kp.vertex_weight[:, None] * verts[kp.vertex_index])
    np.add.at(expect, kp.joint_kp, kp.joint_weight[:, None] * joints[kp.joint_index])
    pset = point_set(model, ["body", "face"])
    got = points_forward(model, params, pset)
    assert pset.names == ("a", "b", "c", "d", "e")
    assert np.allclose(got[:4], expect, atol=1e-12)
    assert np.allclose(got[4], verts[25], atol=1e-12)


def test_global_rigid_invariance(model):
    """Rotating the root about its head and translating moves every point rigidly."""
    params = random_params(model, seed=7)
    pset = point_set(model, ["body"])
    base = points_forward(model, params, pset)
    extra = np.array([0.3, -0.4, 0.2])
    rot = lbs.rodrigues(extra[None])[0]
    theta = params.theta.copy()
    theta[0] = lbs.rotation_log((rot @ lbs.rodrigues(theta[:1])[0])[None])[0]
    root = posed_joints(model, params)[0]
    moved = points_forward(model, params.replace(theta=theta), pset)
    assert np.allclose(moved - root, (base - root) @ rot.T, atol=1e-10)


def test_coupling_is_linear_in_theta(model):
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, model.n_joints, 3))
    assert np.allclose(
        effective_pose(model, a + 2 * b), effective_pose(model, a) + 2 * effective_pose(model, b)
    )
    # A pure twist of joint 2 about its bone axis is shared half and half with joint 3.
    axis = model.joints_template[3] - model.joints_template[2]
    axis /= np.linalg.norm(axis)
    theta = np.zeros((model.n_joints, 3))
    theta[2] = 0.8 * axis
    eff = effective_pose(model, theta)
    assert np.allclose(eff[2], 0.4 * axis) and np.allclose(eff[3], 0.4 * axis)


def numeric_jacobian(model, params, pset, layout, h=1e-6):
    x0 = layout.pack(params)
    cols = []
    for i in range(layout.size):
        d = np.zeros_like(x0)
        d[i] = h
        plus = points_forward(model, layout.unpack(x0 + d, params), pset)
        minus = points_forward(model, layout.unpack(x0 - d, params), pset)
        cols.append((plus - minus) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("groups", [("body",), ("all",), ("hand",)])
@pytest.mark.parametrize("seed", [0, 1])
def test_jacobian_matches_central_differences(model, groups, seed):
    params = random_params(model, seed=seed)
    pset = point_set(model, ["body", "face"])
    layout = free_layout(model, groups, translation=True, shape=True, expression=True)
    plan = JacobianPlan.build(model, pset, layout)
    pts, jac = points_and_jacobian(model, params, plan)
    assert np.allclose(pts, points_forward(model, params, pset))
    num = numeric_jacobian(model, params, pset, layout)
    assert jac.shape == (5, 3, layout.size)
    assert np.allclose(jac, num, atol=1e-6), np.abs(jac - num).max()


def test_jacobian_for_vertex_subset_and_partial_bases(model):
    params = random_params(model, seed=9)
    pset = vertex_point_set(model, np.arange(0, 80, 7))
    layout = free_layout(model, ("body", "hand"), translation=False, shape=2, expression=1)
    plan = JacobianPlan.build(model, pset, layout)
    _, jac = points_and_jacobian(model, params, plan)
    assert np.allclose(jac, numeric_jacobian(model, params, pset, layout), atol=1e-6)


def test_jacobian_at_zero_pose(model):
    params = BodyParams.zeros(model)
    pset = point_set(model, ["body"])
    layout = free_layout(model, ("all",), shape=True, expression=True)
    _, jac = points_and_jacobian(model, params, JacobianPlan.build(model, pset, layout))
    assert np.allclose(jac, numeric_jacobian(model, params, pset, layout), atol=1e-6)


def test_layout_pack_unpack_round_trip(model):
    params = random_params(model)
    layout = free_layout(model, ("hand", "body"), shape=3)
    vec = layout.pack(params)
    assert vec.shape == (layout.size,) == (3 * 7 + 3 + 3,)
    back = layout.unpack(vec, BodyParams.zeros(model))
    assert np.allclose(back.theta[list(layout.joints)], params.theta[list(layout.joints)])
    assert np.allclose(back.phi[:3], params.phi[:3]) and np.all(back.phi[3:] == 0)


def test_jacobian_without_free_joints(model):
    params = random_params(model, seed=11)
    pset = point_set(model, ["body", "face"])
    layout = free_layout(model, (), translation=True, shape=True, expression=True)
    assert layout.joints == ()
    _, jac = points_and_jacobian(model, params, JacobianPlan.build(model, pset, layout))
    assert np.allclose(jac, numeric_jacobian(model, params, pset, layout), atol=1e-6)


def test_joint_point_set_with_offsets_moves_rigidly_and_has_exact_jacobian(model):
    from monocap.body import joint_point_set

    params = random_params(model, seed=3)
    offsets = np.random.default_rng(4).normal(size=(4, 3)) * 0.1
    pset = joint_point_set(model, [2, 2, 5, 7], offsets)
    layout = free_layout(model, ("body", "hand"), translation=True, shape=True)
    _, jac = points_and_jacobian(model, params, JacobianPlan.build(model, pset, layout))
    assert np.allclose(jac, numeric_jacobian(model, params, pset, layout), atol=1e-6)
    # A point at its joint's head plus a rest offset: the offset turns with the bone.
    pts = points_forward(model, params, pset)
    bare = points_forward(model, params, joint_point_set(model, [2, 2, 5, 7]))
    assert np.allclose(np.linalg.norm(pts - bare, axis=1), np.linalg.norm(offsets, axis=1))


def test_unit_row_sums_are_scipys_products_exactly():
    rng = np.random.default_rng(5)
    rows = np.array([0, 0, 0, 2, 3, 3, 5])
    cols = np.array([4, 1, 6, 0, 2, 3, 5])
    mat = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(7, 8))
    x = rng.normal(size=(8, 3))
    x[5] = -0.0  # scipy's sum starts from +0.0: a lone -0.0 comes out +0.0
    x[2] = -x[3]  # an exact cancellation
    sums = UnitRowSums.of(mat)
    got, want = sums(x), mat @ x
    assert got.shape == want.shape and got.tobytes() == want.tobytes()
    assert np.signbit(got[5]).sum() == 0 and not got[1].any()  # row 1 has no entries
    with pytest.raises(ValueError):
        UnitRowSums.of(sp.csr_matrix(np.array([[2.0, 0.0]])))


def test_effective_pose_adds_each_coupling_once(model):
    theta = np.random.default_rng(6).normal(size=(model.n_joints, 3))
    want = theta.copy()
    np.add.at(
        want,
        model.coupling_dst,
        np.einsum("cab,cb->ca", model.coupling_matrix, theta[model.coupling_src]),
    )
    assert effective_pose(model, theta).tobytes() == want.tobytes()
