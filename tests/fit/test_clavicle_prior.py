"""The clavicles' prior centre learned from CMU retargets (monocap.fit.pose_prior)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from monocap.body import load_body_model
from monocap.body.model import BodyParams
from monocap.fit.model import KeypointModel
from monocap.fit.objective import build_problem
from monocap.fit.pose_prior import clavicle_mean, with_pose_prior
from monocap.fit.synthetic import synthetic_measurements

INTR = (1000.0, 1000.0, 640.0, 360.0)


@pytest.fixture(scope="module")
def default():
    model = load_body_model()
    km = KeypointModel(model)
    meas = synthetic_measurements(
        km, BodyParams.zeros(model).replace(t=np.array([0, 0, 4.0])), INTR
    )
    return model, km, build_problem(meas, INTR, model.prior, (1280, 720))


def _mu(problem, model, name):
    block = problem.priors["body"]
    row = [int(j) for j in block.joints].index(list(model.joint_names).index(name))
    return block.mu[3 * row : 3 * row + 3]


@pytest.mark.parametrize("choice", ["learned", "both"])
def test_learned_priors_centre_the_clavicles_on_the_retargets(default, choice):
    model, _, problem = default
    means = clavicle_mean()
    out = with_pose_prior(problem, model, choice)
    for name in ("clavicle.L", "clavicle.R"):
        assert np.allclose(_mu(out, model, name), means[name])
        assert np.allclose(_mu(problem, model, name), 0.0)  # the anatomical centre
    assert np.allclose(means["clavicle.R"], means["clavicle.L"] * [1, -1, -1])  # mirrored
    # The anatomical choice keeps the body model's own centre.
    assert np.allclose(_mu(with_pose_prior(problem, model, "anatomical"), model, "clavicle.L"), 0)


def test_the_shipped_centre_narrows_the_shoulders(default):
    """Posed at the shipped centre the shoulder keypoints are 5-25 % closer than at rest (the
    retargets measure 13-15 %): the reason for the centre, docs/fit.md "Scale"."""
    model, km, _ = default
    names = list(model.joint_names)
    rest = BodyParams.zeros(model)
    theta = rest.theta.copy()
    for name, value in clavicle_mean().items():
        theta[names.index(name)] = value
    width = [
        np.linalg.norm(k[5] - k[2])
        for k in (km.keypoints(p)[:18] for p in (rest, rest.replace(theta=theta)))
    ]
    assert 0.75 < width[1] / width[0] < 0.95


def test_a_broken_file_is_refused(tmp_path):
    path = tmp_path / "clavicle_prior.json"
    path.write_text(
        json.dumps({"joint": "clavicle.L", "mirrored": "clavicle.R", "mean_axis_angle": [0.1, "x"]})
    )
    with pytest.raises(ValueError, match="mean_axis_angle"):
        clavicle_mean(path)
