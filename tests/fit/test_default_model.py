"""The fitter on the shipped default body model, with poses drawn from its own prior."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.body import load_body_model
from monocap.body.model import BodyParams
from monocap.fit import synthetic
from monocap.fit.frame import FitSettings, fit_measurements
from monocap.fit.model import KeypointModel
from monocap.fit.terms import Weights

INTR = (1000.0, 1000.0, 640.0, 360.0)
SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def default():
    model = load_body_model()
    return model, KeypointModel(model)


def prior_pose(model, seed: int, spread: float = 0.5) -> BodyParams:
    """theta = mu + spread * A^-1 z for each prior block (z standard normal), root random."""
    rng = np.random.default_rng(seed)
    p = BodyParams.zeros(model)
    theta = np.zeros_like(p.theta)
    for block in model.prior.values():
        z = rng.normal(size=block.A.shape[0]) * spread
        theta[block.joints] = (block.mu + np.linalg.lstsq(block.A, z, rcond=None)[0]).reshape(-1, 3)
    theta[model.joint_groups["root"][0]] = rng.normal(size=3) * 0.3
    sigma = np.clip(rng.normal(size=model.n_expr) * 0.3, 0.0, 1.0)
    return p.replace(theta=theta, t=np.array([0.1, 0.15, 3.5]), sigma=sigma)


def _errors(model, km, truth, fitted) -> np.ndarray:
    """Root-aligned errors (m) of the joints the priors cover (body and fingers)."""
    used = sorted({int(j) for b in model.prior.values() for j in b.joints} | {0})
    a, b = km.joints(truth), km.joints(fitted)
    return np.linalg.norm((a - a[0]) - (b - b[0]), axis=1)[used]


# These poses are drawn from the anatomical prior, so these tests fit with it; the learned
# prior (the default) is for real poses (docs/fit.md, "Pose prior").
ANATOMICAL = FitSettings(pose_prior="anatomical")


def _fit(km, truth, settings=None, **noise):
    meas = synthetic.synthetic_measurements(km, truth, INTR, np.random.default_rng(9), **noise)
    return fit_measurements(km, meas, INTR, (1280, 720), truth.phi, settings or ANATOMICAL)[0]


def test_exact_data_within_10mm(default):
    # The pose prior (w_p = 200) biases the optimum a little: we see 7-9 mm here.
    model, km = default
    errs = [
        _errors(model, km, t, _fit(km, t).params).mean()
        for t in (prior_pose(model, s) for s in SEEDS)
    ]
    assert np.mean(errs) < 0.010 and max(errs) < 0.012, errs


def test_noise_bounded(default):
    # 2 px and 5 degrees: we see 14-17 mm on these poses.
    model, km = default
    errs = []
    for s in SEEDS:
        truth = prior_pose(model, s)
        fit = _fit(km, truth, noise_px=2.0, noise_deg=5.0)
        assert fit.converged
        errs.append(_errors(model, km, truth, fit.params).mean())
    assert np.mean(errs) < 0.025, errs


def test_missing_keypoints_and_pof_matters(default):
    model, km = default
    truth = prior_pose(model, 1)
    fit = _fit(km, truth, drop=0.3)
    assert fit.converged and _errors(model, km, truth, fit.params).mean() < 0.03
    no_pof = FitSettings(weights=Weights(pof_body=0.0, pof_hand=0.0), pose_prior="anatomical")
    a = km.joints(truth)
    z = []
    for settings in (ANATOMICAL, no_pof):
        b = km.joints(_fit(km, truth, settings).params)
        z.append(np.abs((a[:, 2] - a[0, 2]) - (b[:, 2] - b[0, 2])).mean())
    assert z[1] > 2 * z[0], z


def test_learned_pose_prior_term_is_used_and_keeps_the_fit_exact(default):
    from monocap.body.mixture import load_mixture
    from monocap.fit.objective import frame_residuals
    from monocap.fit.pose_prior import clavicle_mean, with_pose_prior

    model, km = default
    # A pose the mixture finds typical (its heaviest component's mean), fingers from the
    # anatomical prior: with exact data the learned prior must not pull it far away (we see
    # 17 mm: the best component of the min is not always that one; the anatomical prior's
    # bias on its own poses is 5 mm, test_exact_data_within_10mm).
    mix = load_mixture()
    truth = prior_pose(model, 2, spread=0.3)
    theta = truth.theta.copy()
    theta[mix.joints(model)] = mix.means[np.argmax(mix.weights)].reshape(-1, 3)
    # The clavicles, which the mixture leaves out, where the learned prior centres them.
    names = list(model.joint_names)
    for name, value in clavicle_mean().items():
        theta[names.index(name)] = value
    truth = truth.replace(theta=theta)
    fit = _fit(km, truth, FitSettings(pose_prior="learned"))
    assert "body_learned_prior" in fit.terms and fit.converged
    assert _errors(model, km, truth, fit.params).mean() < 0.025
    assert "body_learned_prior" not in _fit(km, truth).terms
    # The term's analytic Jacobian, through the layout, against central differences.
    meas = synthetic.synthetic_measurements(km, truth, INTR)
    problem = _fit_problem(km, meas)
    learned = with_pose_prior(problem, model, "learned")
    covered = set(learned.mixture_joints)
    assert not covered & {int(j) for j in learned.priors["body"].joints}
    assert covered | {int(j) for j in learned.priors["body"].joints} == {
        int(j) for j in problem.priors["body"].joints
    }
    layout = km.layout(("body",), True)
    x0 = layout.pack(truth)

    def term(x):
        p = layout.unpack(x, truth)
        res = frame_residuals(learned, km.evaluate(p, layout), layout, p)
        return next(r for r in res if r.name == "body_learned_prior")

    jac = term(x0).jac
    h = 1e-6
    num = np.stack(
        [(term(x0 + h * e).r - term(x0 - h * e).r) / (2 * h) for e in np.eye(layout.size)], 1
    )
    assert np.allclose(jac, num, atol=1e-5)


def _fit_problem(km, meas):
    from monocap.fit.objective import build_problem

    return build_problem(meas, INTR, km.model.prior, (1280, 720))


def test_hand_restart_only_when_the_warm_cost_jumps(default, monkeypatch):
    # A warm hand stage is solved again from the prior's mean only when its cost ends
    # above RESTART_COST_RATIO x the previous frame's (or that is unknown).
    from monocap.fit import solver

    model, km = default
    truth = prior_pose(model, 0)
    meas = synthetic.synthetic_measurements(km, truth, INTR, np.random.default_rng(3))
    problem = _fit_problem(km, meas)
    stages = solver.default_stages(tuple(model.joint_groups))
    calls: list[str] = []
    real = solver.solve_stage

    def counting(problem, model, params, layout, spec, **how):
        calls.append(spec.name)
        return real(problem, model, params, layout, spec, **how)

    monkeypatch.setattr(solver, "solve_stage", counting)
    first = solver.fit_frame(problem, km, truth, stages, warm=True)
    assert calls.count("L_hand") == 2 and calls.count("R_hand") == 2  # nothing to compare to
    costs = {s.name: s.cost for s in first.stages}
    calls.clear()
    again = solver.fit_frame(problem, km, first.params, stages, warm=True, previous_costs=costs)
    assert calls.count("L_hand") == 1 and calls.count("R_hand") == 1  # same cost: no restart
    calls.clear()
    low = {name: cost / (2 * solver.RESTART_COST_RATIO) for name, cost in costs.items()}
    solver.fit_frame(problem, km, again.params, stages, warm=True, previous_costs=low)
    assert calls.count("L_hand") == 2 and calls.count("R_hand") == 2
