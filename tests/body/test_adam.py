"""The Adam loader on small synthetic files written in the release's formats."""

import json
from pathlib import Path

import numpy as np
import pytest

from monocap import skeleton
from monocap.body import BodyParams, load_body_model, point_set, points_forward, skin_mesh
from monocap.body.adam import COCOREG_FOR_BODY, load_adam
from monocap.errors import BadModelFile, SourceNotFound

N_V, N_J, N_S, N_FACE, N_E = 60, 62, 32, 12, 200


def triplets(mat: np.ndarray) -> list:
    rows, cols = np.nonzero(mat)
    return [[mat.shape[0], mat.shape[1], 0]] + [
        [int(r), int(c), float(mat[r, c])] for r, c in zip(rows, cols, strict=True)
    ]


def write_adam(d: Path, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    smpl_parents = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
    hand_parents = []
    for wrist in (20, 21):
        base = len(smpl_parents) + len(hand_parents)
        for f in range(5):
            for k in range(4):
                hand_parents.append(wrist if k == 0 else base + 4 * f + k - 1)
    parents = smpl_parents + hand_parents
    ids = rng.permutation(1000)[:N_J] + 5  # joint ids need not be 0..J-1
    kintree = [[4294967295] + [int(ids[p]) for p in parents[1:]], [int(i) for i in ids]]
    mu = rng.normal(size=3 * N_V) * 50.0  # centimetres
    U = rng.normal(size=(3 * N_V, N_S))
    jreg = np.zeros((3 * N_J, 3 * N_V))
    for j in range(N_J):
        vs = rng.choice(N_V, 3, replace=False)
        for axis in range(3):
            jreg[3 * j + axis, 3 * vs + axis] = 1.0 / 3
    coco = np.zeros((19, N_V))
    for r in range(19):
        coco[r, rng.choice(N_V, 2, replace=False)] = 0.5
    hand_idx = list(range(1, 21))
    face70 = [17, 19, 21, 22, 27, 30, 33, 36, 37, 38, 39, 48, 54, 62, 66]  # no chin (8)
    face_verts = rng.choice(N_V, len(face70), replace=False)
    data = {
        "adam_J_regressor_big": triplets(jreg),
        "small_coco_reg": triplets(coco),
        "kintree_table": kintree,
        "correspond_adam2lHand_adamIdx": list(range(22, 42)),
        "correspond_adam2lHand_lHandIdx": hand_idx,
        "correspond_adam2rHand_adamIdx": list(range(42, 62)),
        "correspond_adam2rHand_rHandIdx": hand_idx,
        "correspond_adam2face70_face70Idx": face70,
        "correspond_adam2face70_adamIdx": [int(v) for v in face_verts],
        "correspond_adam2cocoear_cocobodyIdx": [16, 17],
        "correspond_adam2cocoear_adamIdx": [1, 2],
        "pose_prior_mu": list(rng.normal(size=72)),
        "pose_prior_A": rng.normal(size=(72, 72)).tolist(),
    }
    (d / "adam_v1_plus2.json").write_text(json.dumps(data))
    (d / "adam_blendshapes_348_delta_norm.json").write_text(
        json.dumps({"mu": mu.tolist(), "Ds": [1.0] * N_S, "Uw1": U.tolist()})
    )
    blend = rng.random((N_V, N_J)) * (rng.random((N_V, N_J)) < 0.05)
    blend[np.arange(N_V), rng.integers(0, N_J, N_V)] += 1.0
    blend /= blend.sum(axis=1, keepdims=True)
    u_exp = rng.normal(size=(3 * N_FACE, N_E)) * 0.01
    fmt = ", ".join
    (d / "InitializeAdamData.h").write_text(
        "#pragma once\nconst double blendW_data[] = {\n"
        + fmt(f"{x:.17g}" for x in blend.ravel())
        + "};\nconst double U_exp_data[] = {"
        + fmt(f"{x:.17g}" for x in u_exp.ravel())
        + "};\n"
    )
    verts = mu.reshape(N_V, 3)
    faces = rng.integers(0, N_V, size=(40, 3))
    uv = rng.random((70, 2))
    uv_faces = rng.integers(0, 70, size=(40, 3))
    lines = [f"v {x} {y} {z}" for x, y, z in verts] + [f"vt {u} {v}" for u, v in uv]
    lines += ["vn 0 0 1"]
    lines += [
        "f " + " ".join(f"{a + 1}/{b + 1}/1" for a, b in zip(f, t, strict=True))
        for f, t in zip(faces, uv_faces, strict=True)
    ]
    (d / "mesh_nofeet.obj").write_text("\n".join(lines) + "\n")
    corr = []
    face_rows = {}
    for v in range(N_V):
        if v < 20:
            src = rng.choice(N_FACE, 3, replace=False)
            w = rng.dirichlet(np.ones(3))
            face_rows[v] = (src, w)
            corr.append(f"{v} 1 {src[0]} {src[1]} {src[2]} {w[0]} {w[1]} {w[2]}")
        else:
            corr.append(f"{v} 0 0 1 2 1 0 0")
    (d / "correspondences_nofeet.txt").write_text("\n".join(corr) + "\n")
    return {
        "mu": mu,
        "U": U,
        "jreg": jreg,
        "coco": coco,
        "blend": blend,
        "u_exp": u_exp,
        "faces": faces,
        "uv": uv,
        "uv_faces": uv_faces,
        "face_rows": face_rows,
        "parents": parents,
        "face_verts": face_verts,
        "face70": face70,
    }


@pytest.fixture(scope="module")
def adam_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("adam")
    return d, write_adam(d)


def test_loads_arrays_in_metres(adam_dir):
    d, ref = adam_dir
    model = load_body_model("adam", d)
    assert model.name == "adam" and model.n_vertices == N_V and model.n_joints == N_J
    assert model.n_shape == 30 and model.n_expr == N_E
    flip = np.array([1.0, -1.0, -1.0])  # Adam's y up, z front -> our y down, z back
    assert np.allclose(model.template, ref["mu"].reshape(N_V, 3) * 0.01 * flip)
    basis = ref["U"][:, :30].reshape(N_V, 3, 30) * 0.01 * flip[:, None]
    assert np.allclose(model.shape_basis, basis)
    joints = (ref["jreg"] @ ref["mu"]).reshape(N_J, 3) * 0.01 * flip
    assert np.allclose(model.joints_template, joints)
    assert model.parents.tolist() == ref["parents"]
    assert np.array_equal(model.faces, ref["faces"]) and np.allclose(model.uv, ref["uv"])
    assert np.array_equal(model.uv_faces, ref["uv_faces"])
    dense = np.zeros((N_V, N_J))
    np.put_along_axis(dense, model.skin_index, model.skin_weight, axis=1)
    assert np.allclose(dense, ref["blend"])
    assert model.joint_names[20] == "L_wrist" and model.joint_names[22] == "L_thumb1"
    block = model.prior["body"]  # SMPL's 72-dim prior on Adam's first 22 joints
    assert block.A.shape == (72, 66) and block.joints.tolist() == list(range(22))
    # Same prior value for a pose and its image in our frame.
    rng = np.random.default_rng(2)
    theta_adam = rng.normal(size=(22, 3))
    data = json.loads((d / "adam_v1_plus2.json").read_text())
    a = np.asarray(data["pose_prior_A"])[:, :66]
    mu = np.asarray(data["pose_prior_mu"])[:66]
    ours = theta_adam * np.array([1.0, -1.0, -1.0])
    assert np.allclose(a @ (theta_adam.ravel() - mu), block.A @ (ours.ravel() - block.mu))


def test_expression_basis_follows_correspondences(adam_dir):
    d, ref = adam_dir
    model = load_adam(d)
    assert model.expr_vertices.tolist() == list(range(20))
    basis = ref["u_exp"].reshape(N_FACE, 3, N_E)
    src, w = ref["face_rows"][7]
    expect = np.einsum("k,kae->ae", w, basis[src])  # x100 (reader) x 0.01 (cm -> m)
    expect *= np.array([1.0, -1.0, -1.0])[:, None]
    assert np.allclose(model.expr_basis[7], expect)


def test_keypoints(adam_dir):
    d, ref = adam_dir
    model = load_adam(d)
    zero = BodyParams.zeros(model)
    verts = skin_mesh(model, zero)
    assert np.allclose(verts, model.template)
    body = points_forward(model, zero, point_set(model, ["body"]))
    for k, name in enumerate(skeleton.BODY_KEYPOINTS):
        assert np.allclose(body[k], ref["coco"][COCOREG_FOR_BODY[name]] @ verts)
    hand = points_forward(model, zero, point_set(model, ["L_hand"]))
    assert np.allclose(hand[0], model.joints_template[20])
    assert np.allclose(hand[20], model.joints_template[41])
    face = model.keypoints["face"]
    assert "chin" not in face.names and "R_eye_upper" in face.names
    pts = points_forward(model, zero, point_set(model, ["face"]))
    i = face.names.index("R_eye_upper")  # mean of face-70 points 37 and 38
    v37, v38 = (ref["face_verts"][ref["face70"].index(j)] for j in (37, 38))
    assert np.allclose(pts[i], 0.5 * (verts[v37] + verts[v38]))
    assert "L_foot" not in model.keypoints  # feet vertex ids exist only on the real mesh


def test_missing_and_bad_files(tmp_path, adam_dir):
    with pytest.raises(SourceNotFound):
        load_adam(tmp_path)
    d, _ = adam_dir
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in d.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    (bad / "InitializeAdamData.h").write_text("const double blendW_data[] = {1, 2, 3};\n")
    with pytest.raises(BadModelFile):
        load_adam(bad)
    (bad / "adam_v1_plus2.json").write_text("{not json")
    with pytest.raises(BadModelFile):
        load_adam(bad)
