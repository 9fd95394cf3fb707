import numpy as np
import pytest

from monocap.body import BodyParams, read_body_model, save_body_model, skin_mesh
from monocap.body.keypoints import point_set, points_forward
from monocap.errors import BadModelFile, SourceNotFound


def test_save_and_read_round_trip(model, tmp_path):
    path = tmp_path / "m.npz"
    save_body_model(model, path)
    back = read_body_model(path)
    assert back.joint_names == model.joint_names and back.expr_names == model.expr_names
    assert np.allclose(back.template, model.template, atol=1e-6)
    assert back.joint_groups == model.joint_groups
    assert set(back.keypoints) == set(model.keypoints) and set(back.prior) == set(model.prior)
    rng = np.random.default_rng(0)
    params = BodyParams(
        rng.normal(size=(model.n_joints, 3)),
        rng.normal(size=3),
        rng.normal(size=model.n_shape),
        rng.normal(size=model.n_expr),
    )
    assert np.allclose(skin_mesh(back, params), skin_mesh(model, params), atol=1e-5)
    pset, pset2 = point_set(model, ["body", "face"]), point_set(back, ["body", "face"])
    assert np.allclose(
        points_forward(back, params, pset2), points_forward(model, params, pset), atol=1e-5
    )


def test_bad_files(model, tmp_path):
    with pytest.raises(SourceNotFound):
        read_body_model(tmp_path / "missing.npz")
    path = tmp_path / "m.npz"
    save_body_model(model, path)
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(path.read_bytes()[:500])
    with pytest.raises(BadModelFile):
        read_body_model(truncated)
    with np.load(path, allow_pickle=False) as data:
        arrays = dict(data)
    arrays["format_version"] = np.asarray(99)
    np.savez(tmp_path / "v.npz", **arrays)
    with pytest.raises(BadModelFile, match="format 99"):
        read_body_model(tmp_path / "v.npz")
    arrays["format_version"] = np.asarray(1)
    arrays["faces"] = arrays["faces"] + 1000
    np.savez(tmp_path / "f.npz", **arrays)
    with pytest.raises(BadModelFile, match="faces"):
        read_body_model(tmp_path / "f.npz")
    del arrays["template"]
    np.savez(tmp_path / "k.npz", **arrays)
    with pytest.raises(BadModelFile):
        read_body_model(tmp_path / "k.npz")
