"""The learned pose prior: mixture residuals, densities, the file, and its fit term."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from monocap.body import load_body_model
from monocap.body.mixture import (
    PoseMixture,
    load_mixture,
    log_density,
    mixture_residuals,
    read_mixture,
    save_mixture,
)
from monocap.errors import BadModelFile


def small_mixture(seed: int = 0, k: int = 3, dim: int = 6) -> PoseMixture:
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(k, dim))
    chol = []
    for _ in range(k):
        a = rng.normal(size=(dim, dim))
        chol.append(np.linalg.cholesky(a @ a.T + dim * np.eye(dim)))
    w = rng.random(k) + 0.2
    return PoseMixture(("a", "b"), w / w.sum(), means, np.asarray(chol), '{"test": 1}')


def test_residuals_are_the_best_component_and_exactly_differentiated():
    mix = small_mixture()
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(size=6)
        r, jac, k = mixture_residuals(mix, x)
        energies = [
            float(np.sum((mix.chol[c].T @ (x - mix.means[c])) ** 2) + mix.constants[c])
            for c in range(3)
        ]
        assert k == int(np.argmin(energies)) and np.isclose(r @ r, min(energies))
        h = 1e-6
        num = np.stack(
            [
                (mixture_residuals(mix, x + h * e)[0] - mixture_residuals(mix, x - h * e)[0])
                / (2 * h)
                for e in np.eye(6)
            ],
            axis=1,
        )
        assert np.allclose(jac, num, atol=1e-6)
    assert mix.constants.min() == 0.0


def test_log_density_matches_scipy():
    mix = small_mixture(2)
    x = np.random.default_rng(3).normal(size=(4, 6))
    want = np.log(
        sum(
            w * multivariate_normal(m, np.linalg.inv(c @ c.T)).pdf(x)
            for w, m, c in zip(mix.weights, mix.means, mix.chol, strict=True)
        )
    )
    assert np.allclose(log_density(mix, x), want)


def test_file_round_trip_and_bad_files(tmp_path):
    mix = small_mixture()
    save_mixture(tmp_path / "m.npz", mix)
    back = read_mixture(tmp_path / "m.npz")
    assert back.joint_names == mix.joint_names and json.loads(back.provenance) == {"test": 1}
    assert np.allclose(back.means, mix.means, atol=1e-6)
    np.savez(tmp_path / "bad.npz", kind=np.asarray("x"))
    with pytest.raises(BadModelFile):
        read_mixture(tmp_path / "bad.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(BadModelFile):
        read_mixture(tmp_path / "junk.npz")


def test_shipped_mixture_fits_the_default_model_and_says_where_it_is_from():
    mix = load_mixture()
    model = load_body_model()
    joints = mix.joints(model)
    assert len(joints) == len(set(joints.tolist())) and mix.means.shape[1] == 3 * len(joints)
    assert not set(joints.tolist()) & {0}  # never the root: its rotation is the view
    prov = json.loads(mix.provenance)
    assert "mocap.cs.cmu.edu" in prov["source"] and "training subjects" in prov["data"]
    assert prov["components"] == mix.n_components
    # The rest pose and a crouch are plausible; a knee bent backwards is not.
    knee = mix.joint_names.index("lowerleg01.L")
    rest = np.zeros((1, mix.means.shape[1]))
    bad = rest.copy()
    flex = model.limit_frames[model.joint("lowerleg01.L")][:, 1]
    bad[0, 3 * knee : 3 * knee + 3] = -np.radians(60) * flex
    assert log_density(mix, rest)[0] > log_density(mix, bad)[0] + 10
