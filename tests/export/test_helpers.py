"""Helper joints: the written .glb played in numpy by a reader of JOINTS_0 alone (three.js)
and by a reader of every set, on a small synthetic model (helpers fitted at export time) and
on the default model (the shipped table)."""

from __future__ import annotations

import numpy as np
import pytest
from gltf_player import key_times, node_worlds, skinned_vertices

from monocap.body import BodyParams, skin_mesh
from monocap.body.model import BodyModel, KeypointGroup
from monocap.export import glb, helpers
from monocap.export.influences import Influences, skin_with, truncated_influences
from monocap.export.mesh import split_at_seams
from monocap.export.rig import RigMotion, rig_motion, to_y_up

N_J, N_V = 9, 160


def chain_model(seed: int = 3) -> BodyModel:
    """Two limbs off a root (9 joints), each vertex pulled by up to 6 joints along its limb."""
    rng = np.random.default_rng(seed)
    parents = np.array([-1, 0, 1, 2, 3, 0, 5, 6, 7])
    heads = np.zeros((N_J, 3))
    heads[1:5, 0] = 0.15 * np.arange(1, 5)
    heads[5:, 0] = -0.15 * np.arange(1, 5)
    limb = rng.integers(0, 2, N_V)
    along = rng.uniform(0, 4, N_V)
    template = np.stack([np.where(limb, -1, 1) * 0.15 * along, rng.normal(0, 0.04, N_V)], 1)
    template = np.concatenate([template, rng.normal(0, 0.04, (N_V, 1))], 1)
    chains = [np.array([0, 1, 2, 3, 4]), np.array([0, 5, 6, 7, 8])]
    k = 6
    skin_index = np.zeros((N_V, k), np.int64)
    skin_weight = np.zeros((N_V, k))
    for v in range(N_V):
        joints = list(chains[limb[v]]) + [chains[1 - limb[v]][1]]
        w = np.exp(-(((np.arange(5) - along[v]) / 0.9) ** 2))
        w = np.append(w, 0.15 * rng.random())  # a little of the other limb too
        count = rng.integers(3, k + 1)
        keep = np.argsort(-w)[:count]
        skin_index[v, : len(keep)] = np.asarray(joints)[keep]
        skin_weight[v, : len(keep)] = w[keep] / w[keep].sum()
    faces = np.stack([np.arange(N_V - 2), np.arange(1, N_V - 1), np.arange(2, N_V)], 1)
    none = np.zeros(0, np.int64)
    kp = KeypointGroup(("a",), np.array([0]), np.array([0]), np.array([1.0]), none, none, none)
    return BodyModel(
        name="chain",
        source="tests",
        joint_names=tuple(f"j{i}.L" for i in range(N_J)),
        parents=parents,
        template=template,
        faces=faces,
        uv=rng.random((N_V, 2)),
        uv_faces=faces.copy(),
        shape_basis=rng.normal(size=(N_V, 3, 2)) * 0.01,
        joints_template=heads,
        joints_shape_basis=np.zeros((N_J, 3, 2)),
        expr_names=(),
        expr_vertices=none,
        expr_basis=np.zeros((0, 3, 0)),
        skin_index=skin_index,
        skin_weight=skin_weight,
        keypoints={"body": kp},
        joint_groups={"arms": tuple(range(1, N_J))},
        coupling_dst=none,
        coupling_src=none,
        coupling_matrix=np.zeros((0, 3, 3)),
        prior={},
        limit_frames=np.broadcast_to(np.eye(3), (N_J, 3, 3)).copy(),
        limit_lower=np.full((N_J, 3), -1.0),
        limit_upper=np.full((N_J, 3), 1.0),
    )


def smooth_motion(model: BodyModel, n: int, amp: float, seed: int = 7) -> np.ndarray:
    """(n, J, 3) poses: each joint swinging on its own slow sine (so keys are close)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(model.n_joints, 3)) * amp
    w = rng.uniform(0.5, 1.5, size=(model.n_joints, 3))
    ph = rng.uniform(0, 2 * np.pi, size=(model.n_joints, 3))
    t = np.arange(n)[:, None, None] * 0.15
    theta = a * np.sin(w * t + ph)
    theta[:, 0] = 0.0
    return theta


def write(model: BodyModel, theta: np.ndarray, phi: np.ndarray, **kw) -> tuple[dict, bytes]:
    n = len(theta)
    t = np.zeros((n, 3))
    motion = rig_motion(model, theta, t, phi, np.arange(n) / 10.0)
    content = glb.GlbContent(motion, np.zeros((n, model.n_expr)), phi, {}, **kw)
    return glb.read_glb(glb.glb_bytes(model, content))


def ours(model: BodyModel, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    src = split_at_seams(model).source
    p = BodyParams(theta, np.zeros(3), phi, np.zeros(model.n_expr))
    return to_y_up(skin_mesh(model, p))[src]


@pytest.fixture(scope="module")
def chain() -> BodyModel:
    return chain_model()


def test_chain_model_needs_helpers(chain) -> None:
    fit = helpers.helper_table(chain)  # no table for it: fitted on the generic poses
    assert len(fit.coeff) > 0 and (fit.index < N_J + len(fit.coeff)).all()
    assert np.allclose(fit.weight.sum(axis=1), 1.0) and (fit.weight >= 0).all()
    # Each helper's blend is the weights of its anchor vertex: exact for it.
    eff = fit.effective_weights(N_J)
    full = np.zeros((N_V, N_J))
    np.add.at(
        full, (np.repeat(np.arange(N_V), 6), chain.skin_index.ravel()), chain.skin_weight.ravel()
    )
    assert np.allclose(eff[fit.anchor], full[fit.anchor])


def test_layers_sum_to_the_full_weights(chain) -> None:
    fit = helpers.helper_table(chain)
    layers = helpers.layered(fit, chain.skin_index, chain.skin_weight)
    n_atoms = N_J + len(fit.coeff) + len(layers.copies)
    assert layers.index.shape[1] % 4 == 0 and (layers.index < n_atoms).all()
    assert (layers.weight >= 0).all() and np.allclose(layers.weight.sum(axis=1), 1.0)
    assert ((layers.alpha > 0) & (layers.alpha <= 1)).all()
    # Set 0 renormalised is the four-influence skinning.
    set0 = layers.weight[:, :4] / layers.weight[:, :4].sum(axis=1, keepdims=True)
    assert np.allclose(np.sort(set0, axis=1), np.sort(fit.weight, axis=1))
    # A joint is never twice among one vertex's influences (glTF forbids it).
    for v in range(N_V):
        used = layers.index[v][layers.weight[v] > 0]
        assert len(used) == len(set(used.tolist()))
    # All sets together, in joint terms (helpers as their blends, copies as their joint).
    atoms = np.concatenate([np.eye(N_J), fit.coeff, np.eye(N_J)[layers.copies]])
    total = np.einsum("vk,vkj->vj", layers.weight, atoms[layers.index])
    full = np.zeros((N_V, N_J))
    np.add.at(
        full, (np.repeat(np.arange(N_V), 6), chain.skin_index.ravel()), chain.skin_weight.ravel()
    )
    assert np.abs(total - full).max() < 1e-9


@pytest.mark.parametrize("amp", [0.3, 0.6])
def test_four_influence_reader_and_all_sets_reader(chain, amp) -> None:
    phi = np.array([0.4, -0.3])
    theta = smooth_motion(chain, 12, amp)
    doc, blob = write(chain, theta, phi)
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    assert {"JOINTS_0", "WEIGHTS_0", "JOINTS_1", "WEIGHTS_1"} <= set(attrs)
    times = key_times(doc, blob)
    trunc = truncated_influences(chain, 4)
    src = split_at_seams(chain).source
    for key in range(0, 12, 3):
        truth = ours(chain, theta[key], phi)
        # Every set: the model's skinning, to float32 storage and the helpers' 16-bit
        # rotations (glb.QUANTIZED_HELPER_CHANNELS): within 0.01 mm.
        assert np.abs(skinned_vertices(doc, blob, times[key]) - truth).max() < 1e-5
        # JOINTS_0 / WEIGHTS_0 alone, renormalised: within 3 mm, where the four strongest of
        # the plain influences are centimetres off.
        four = np.linalg.norm(skinned_vertices(doc, blob, times[key], sets=1) - truth, axis=1)
        p = BodyParams(theta[key], np.zeros(3), phi, np.zeros(0))
        plain = to_y_up(skin_with(chain, p, trunc))[src]
        worst_plain = np.linalg.norm(plain - truth, axis=1).max()
        assert four.max() < 3e-3 and four.max() < 0.3 * worst_plain


def test_between_keys_the_helpers_follow_the_joints(chain) -> None:
    """Players interpolate every node between keys: the helper nodes' factors are kept
    continuous, so the mesh between keys (here between the helpers' own keys too) stays on
    the one the interpolated joints give."""
    phi = np.zeros(2)
    theta = smooth_motion(chain, 12, 0.5)
    doc, blob = write(chain, theta, phi)
    plain_doc, plain_blob = write(chain, theta, phi, helpers=False)
    times = key_times(doc, blob)
    for t in np.concatenate([0.75 * times[:-1] + 0.25 * times[1:], (times[:-1] + times[1:]) / 2]):
        with_helpers = skinned_vertices(doc, blob, t)
        plain = skinned_vertices(plain_doc, plain_blob, t)
        assert np.linalg.norm(with_helpers - plain, axis=1).max() < 0.5e-3


def test_helper_nodes_carry_their_blend(chain) -> None:
    doc, blob = write(chain, smooth_motion(chain, 4, 0.4), np.zeros(2))
    world, _ = node_worlds(doc, blob, key_times(doc, blob)[2])
    nodes = doc["nodes"]
    names = [n["name"] for n in nodes]
    skin = doc["skins"][0]
    from gltf_player import accessor

    ibm = accessor(doc, blob, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    mats = {names[n]: world[n] @ ibm[i] for i, n in enumerate(skin["joints"])}
    blended = [n for n in nodes if "monocap_blend" in n.get("extras", {})]
    assert blended and all(n["name"].startswith(glb.HELPER_PREFIX) for n in blended)
    for n in blended:
        blend = n["extras"]["monocap_blend"]
        assert abs(sum(blend.values()) - 1) < 1e-9
        expect = sum(c * mats[j] for j, c in blend.items())
        # The helpers' rotations are 16-bit (glb.QUANTIZED_HELPER_CHANNELS): about 6e-5 rad.
        assert np.abs(mats[n["name"]] - expect).max() < 5e-5


def test_no_helpers_writes_the_plain_skeleton(chain) -> None:
    doc, _ = write(chain, smooth_motion(chain, 3, 0.3), np.zeros(2), helpers=False)
    assert len(doc["skins"][0]["joints"]) == N_J
    assert not any(n["name"].startswith(glb.HELPER_PREFIX) for n in doc["nodes"])


def test_shipped_table_is_the_default_models(model) -> None:
    """tools/fit_helpers.py wrote the table for the current default model and settings."""
    from importlib import resources

    path = resources.files("monocap.data") / helpers.TABLE_NAME
    with np.load(str(path), allow_pickle=False) as z:
        assert str(z["model_key"]) == helpers.model_key(model), "rerun tools/fit_helpers.py"
    fit = helpers.helper_table(model)
    assert 0 < len(fit.coeff) <= helpers.MAX_HELPERS


def test_collapsing_blend_is_refused_and_the_file_falls_back(chain, caplog, monkeypatch) -> None:
    """Half of a joint and half of one turned a half turn from it have no TRS form (the
    blend flattens): bake refuses it, and the .glb is then written with the plain
    influences and a warning."""
    rot = np.stack([np.eye(3), np.diag([-1.0, -1.0, 1.0])])[None]  # (1, 2, 3, 3)
    coeff = np.array([[0.5, 0.5]])
    flat = RigMotion(
        names=("a", "b"),
        parents=np.array([-1, 0]),
        rest_heads=np.zeros((2, 3)),
        offsets=np.zeros((2, 3)),
        rotations=rot,
        root_positions=np.zeros((1, 3)),
        times=np.zeros(1),
    )
    with pytest.raises(ValueError, match="collapses"):
        helpers.bake(coeff, np.zeros((1, 3)), flat)

    def refuse(*args, **kwargs):
        raise helpers.BlendCollapse("a helper's blend collapses (test)")
        yield  # a generator, as bake_chunks is

    monkeypatch.setattr(helpers, "bake_chunks", refuse)
    theta = smooth_motion(chain, 2, 0.3)
    doc, blob = write(chain, theta, np.zeros(2))
    assert len(doc["skins"][0]["joints"]) == N_J and "without helper joints" in caplog.text
    truth = ours(chain, theta[1], np.zeros(2))
    assert np.abs(skinned_vertices(doc, blob, key_times(doc, blob)[1]) - truth).max() < 2e-6


def test_effective_weights_skin_like_the_file(chain) -> None:
    """The tool's shortcut (the four influences as joint weights) is what the file plays."""
    phi = np.zeros(2)
    theta = smooth_motion(chain, 3, 0.5)
    doc, blob = write(chain, theta, phi)
    fit = helpers.helper_table(chain)
    inf = Influences(np.tile(np.arange(N_J), (N_V, 1)), fit.effective_weights(N_J))
    p = BodyParams(theta[2], np.zeros(3), phi, np.zeros(0))
    src = split_at_seams(chain).source
    shortcut = to_y_up(skin_with(chain, p, inf))[src]
    played = skinned_vertices(doc, blob, key_times(doc, blob)[2], sets=1)
    assert np.abs(played - shortcut).max() < 1e-5  # 16-bit helper rotations


def test_no_helpers_option(work, model, tmp_path) -> None:
    from typer.testing import CliRunner

    from monocap.cli.app import app

    out = tmp_path / "plain.glb"
    res = CliRunner().invoke(app, ["export", str(work.root), "--to", str(out), "--no-helpers"])
    assert res.exit_code == 0, res.output
    doc, _ = glb.read_glb(out.read_bytes())
    assert len(doc["skins"][0]["joints"]) == model.n_joints
    res = CliRunner().invoke(
        app, ["export", str(work.root), "--to", str(tmp_path / "a.bvh"), "--no-helpers"]
    )
    assert res.exit_code == 2 and "--no-helpers applies to .glb" in res.output


def test_four_influences_through_helpers_alone(chain) -> None:
    """``helper_four`` (the FBX for readers of four): one set, the helpers' four
    influences, no joint copies; every reader then plays the four-influence skinning."""
    phi = np.zeros(2)
    theta = smooth_motion(chain, 3, 0.5)
    doc, blob = write(chain, theta, phi, max_influences=4, helper_four=True)
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    assert "JOINTS_0" in attrs and "JOINTS_1" not in attrs
    assert not any(n["name"].startswith(f"{glb.HELPER_PREFIX}copy_") for n in doc["nodes"])
    fit = helpers.helper_table(chain)
    assert len(doc["skins"][0]["joints"]) == N_J + len(fit.coeff)
    inf = Influences(np.tile(np.arange(N_J), (N_V, 1)), fit.effective_weights(N_J))
    p = BodyParams(theta[2], np.zeros(3), phi, np.zeros(0))
    shortcut = to_y_up(skin_with(chain, p, inf))[split_at_seams(chain).source]
    played = skinned_vertices(doc, blob, key_times(doc, blob)[2])
    assert np.abs(played - shortcut).max() < 1e-5  # 16-bit helper rotations


def test_baked_in_chunks_as_at_once(chain) -> None:
    """The helpers baked a few frames at a time (as the file is written) are the same keys
    as baked in one piece, quaternion signs continuous across the chunks."""
    theta = smooth_motion(chain, 11, 0.6)
    motion = rig_motion(chain, theta, np.zeros((11, 3)), np.zeros(2), np.arange(11) / 10.0)
    fit = helpers.helper_table(chain)
    rest = to_y_up(chain.template)[fit.anchor]
    whole = list(helpers.bake_chunks(fit.coeff, rest, motion, chunk=64))
    parts = list(helpers.bake_chunks(fit.coeff, rest, motion, chunk=3))
    assert len(whole) == 1 and len(parts) == 4
    for name in ("translation", "turn", "axes", "scale"):
        joined = np.concatenate([getattr(m, name) for _, m in parts])
        assert np.allclose(joined, getattr(whole[0][1], name), atol=1e-6), name
    q = whole[0][1].turn
    assert (np.einsum("fhc,fhc->fh", q[1:], q[:-1]) > 0).all()


def test_helper_keys_between_the_joints_keys(chain) -> None:
    """``helper_keys`` 2: the helpers are keyed half-way between the joints' keys too,
    baked from the joints as players interpolate them: exact there as at the keys."""
    phi = np.zeros(2)
    theta = smooth_motion(chain, 6, 0.9)
    doc, blob = write(chain, theta, phi, helper_keys=2)
    plain_doc, plain_blob = write(chain, theta, phi, helpers=False)
    times = key_times(doc, blob)
    inputs = {s["input"] for s in doc["animations"][0]["samplers"]}
    assert sorted(doc["accessors"][i]["count"] for i in inputs) == [6, 11]
    for t in (times[:-1] + times[1:]) / 2:
        got = skinned_vertices(doc, blob, t)
        ref = skinned_vertices(plain_doc, plain_blob, t)
        assert np.abs(got - ref).max() < 1e-5  # 16-bit helper rotations
