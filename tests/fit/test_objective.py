"""The stage objective (monocap.fit.objective.StageObjective) against the named terms.

Each solver stage evaluates its residuals through a StageObjective, which works out the
constant parts once and evaluates only the keypoints its terms use; it must give the
residual vector and Jacobian of stacking frame_residuals, row for row.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from human import INTR, SIZE, random_pose

from monocap.body import keypoints as bk
from monocap.body.mixture import PoseMixture
from monocap.fit import synthetic
from monocap.fit.objective import build_problem
from monocap.fit.solver import default_stages, stacked, stage_objective


def _problem(human, km, seed, mode="perspective", drop=0.3):
    truth = random_pose(human, seed)
    rng = np.random.default_rng(seed)
    meas = synthetic.synthetic_measurements(km, truth, INTR, rng, noise_px=2.0, noise_deg=5.0)
    # Missing and partly confident detections, and one NaN keypoint and direction.
    kps = {}
    for g, kp in meas.keypoints.items():
        conf = np.where(rng.random(len(kp.conf)) < drop, 0.0, rng.uniform(0.3, 1.0, len(kp.conf)))
        uv = kp.uv.copy()
        uv[0] = np.nan
        kps[g] = dataclasses.replace(kp, conf=conf, uv=uv)
    pofs = {}
    for g, po in meas.pofs.items():
        dirs = po.dirs.copy()
        dirs[-1] = np.nan
        pofs[g] = dataclasses.replace(po, dirs=dirs, conf=rng.uniform(0.0, 1.0, len(po.conf)))
    meas = dataclasses.replace(meas, keypoints=kps, pofs=pofs)
    problem = build_problem(meas, INTR, human.prior, SIZE, mode)
    # A two-component learned prior over three joints.
    joints = (1, 2, 3)
    d = 3 * len(joints)
    chol = np.stack([np.tril(rng.normal(size=(d, d))) + 3 * np.eye(d) for _ in range(2)])
    mix = PoseMixture(
        tuple(human.joint_names[j] for j in joints),
        np.array([0.4, 0.6]),
        rng.normal(scale=0.2, size=(2, d)),
        chol,
    )
    problem = dataclasses.replace(
        problem, mixture=mix, mixture_joints=joints, shape_mean=rng.normal(size=human.n_shape)
    )
    start = random_pose(human, seed + 100, phi=rng.normal(size=human.n_shape))
    return problem, start


@pytest.mark.parametrize("mode", ["perspective", "weak"])
@pytest.mark.parametrize("seed", [0, 1])
def test_every_stage_objective_equals_the_stacked_terms(human, km, mode, seed):
    problem, params = _problem(human, km, seed, mode)
    for shape in (False, True):
        for spec in default_stages(tuple(human.joint_groups), shape=shape):
            layout = km.layout(
                spec.groups, spec.translation, spec.shape, spec.expression, spec.with_parents
            )
            objective = stage_objective(
                problem, km, layout, spec.torso_only, spec.palm_only, spec.terms
            )
            r, jac = objective(params)
            mk = km.evaluate(params, layout)
            r0, jac0 = stacked(
                problem, mk, layout, params, spec.torso_only, spec.palm_only, include=spec.terms
            )
            assert r.shape == r0.shape and jac.shape == jac0.shape, spec.name
            assert len(r) > 0, spec.name
            np.testing.assert_allclose(r, r0, rtol=0, atol=1e-12, err_msg=spec.name)
            np.testing.assert_allclose(jac, jac0, rtol=0, atol=1e-12, err_msg=spec.name)


def test_objective_with_every_term_and_exclusions(human, km):
    problem, params = _problem(human, km, 2, drop=0.0)
    layout = km.layout(tuple(human.joint_groups), True, True, True)
    for exclude in ((), ("shape",), ("body_prior", "body_learned_prior", "L_hand_2d")):
        r, jac = stage_objective(problem, km, layout, exclude=exclude)(params)
        r0, jac0 = stacked(problem, km.evaluate(params, layout), layout, params, exclude=exclude)
        np.testing.assert_allclose(r, r0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(jac, jac0, rtol=0, atol=1e-12)
    # Nothing free: residuals only.
    fixed = km.layout((), translation=False)
    r, jac = stage_objective(problem, km, fixed)(params)
    r0, jac0 = stacked(problem, km.evaluate(params, fixed), fixed, params)
    np.testing.assert_allclose(r, r0, rtol=0, atol=1e-12)
    assert jac.shape == jac0.shape == (len(r0), 0)


def test_keypoint_rows_evaluate_as_in_the_whole_set(human, km):
    params = random_pose(human, 5, phi=np.linspace(-1, 1, human.n_shape))
    rows = (0, 3, 4, 20, len(km.points.names) - 1)
    for layout in (
        km.layout(("torso", "arms"), True, True, True),
        km.layout(("L_hand",), False, with_parents=True),
        km.layout((), False, expression=True),
    ):
        mk = km.evaluate(params, layout)
        pts, jac = km.evaluate_rows(params, layout, rows)
        np.testing.assert_allclose(pts, mk.points[list(rows)], rtol=0, atol=1e-14)
        np.testing.assert_allclose(jac, mk.d_points[list(rows)], rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="increasing"):
        bk.subset(human, km.points, (3, 1))
