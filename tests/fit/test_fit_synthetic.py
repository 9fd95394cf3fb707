"""Fitting synthetic measurements made from the model with known parameters."""

from __future__ import annotations

import numpy as np
import pytest
from human import INTR, SIZE, body_joints, random_pose, root_relative_errors

from monocap.fit import synthetic
from monocap.fit.frame import FitSettings, fit_measurements, total
from monocap.fit.terms import Weights

SEEDS = (1, 3, 4)


def _fit(km, meas, phi, settings=None, previous=None, previous_cost=None):
    return fit_measurements(
        km, meas, INTR, SIZE, phi, settings or FitSettings(), previous, previous_cost=previous_cost
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_exact_data_recovers_joints_within_10mm(human, km, seed):
    truth = random_pose(human, seed)
    meas = synthetic.synthetic_measurements(km, truth, INTR)
    fit, problem, warm = _fit(km, meas, truth.phi)
    err = root_relative_errors(human, km, truth, fit.params)
    assert fit.converged and not warm
    assert err.mean() < 0.010, f"MPJPE {err.mean() * 1000:.1f} mm"
    assert fit.reprojection_px["body"] < 1.0
    names = [s.name for s in fit.stages]
    assert names == ["torso", "limbs", "feet_init", "body", "feet", "face", "L_hand", "R_hand"]
    assert set(fit.terms) >= {
        "body_2d",
        "body_pof",
        "L_hand_2d",
        "R_hand_pof",
        "face_2d",
        "L_foot_2d",
        "body_prior",
        "shape",
        "expression",
    }


def test_noise_keeps_error_bounded(human, km):
    # 2 px keypoint noise and 5 degree POF tilts: MPJPE stays under 40 mm (we see 10-30).
    errs = []
    for seed in SEEDS:
        truth = random_pose(human, seed)
        meas = synthetic.synthetic_measurements(
            km, truth, INTR, np.random.default_rng(seed), noise_px=2.0, noise_deg=5.0
        )
        fit, _, _ = _fit(km, meas, truth.phi)
        errs.append(root_relative_errors(human, km, truth, fit.params).mean())
        assert fit.reprojection_px["body"] < 6.0
    assert np.mean(errs) < 0.040, [f"{e * 1000:.1f}" for e in errs]


def test_thirty_percent_missing_still_converges(human, km):
    truth = random_pose(human, 1)
    meas = synthetic.synthetic_measurements(km, truth, INTR, np.random.default_rng(7), drop=0.3)
    dropped = sum(int(np.sum(k.conf == 0)) for k in meas.keypoints.values())
    assert dropped > 0.2 * sum(len(k.conf) for k in meas.keypoints.values())
    fit, _, _ = _fit(km, meas, truth.phi)
    assert fit.converged
    assert root_relative_errors(human, km, truth, fit.params).mean() < 0.030


def test_body_only(human, km):
    truth = random_pose(human, 3)
    meas = synthetic.synthetic_measurements(km, truth, INTR, groups=("body",), pof_groups=("body",))
    fit, _, _ = _fit(km, meas, truth.phi)
    assert set(fit.terms) & {"L_hand_2d", "face_2d"} == set()
    body = [j for j in body_joints(human) if "ankle" not in human.joint_names[j]]
    err = root_relative_errors(human, km, truth, fit.params)[body]
    assert fit.converged and err.mean() < 0.015


def test_with_hands_recovers_fingers(human, km):
    truth = random_pose(human, 4)
    meas = synthetic.synthetic_measurements(km, truth, INTR, groups=("body", "L_hand", "R_hand"))
    fit, _, _ = _fit(km, meas, truth.phi)
    err = root_relative_errors(human, km, truth, fit.params)
    hands = list(human.joint_groups["L_hand"]) + list(human.joint_groups["R_hand"])
    assert err[hands].mean() < 0.012
    assert fit.reprojection_px["L_hand"] < 1.0 and fit.reprojection_px["R_hand"] < 1.0


def test_with_face_recovers_expression(human, km):
    truth = random_pose(human, 1)
    meas = synthetic.synthetic_measurements(km, truth, INTR, groups=("body", "face"))
    fit, _, _ = _fit(km, meas, truth.phi)
    assert fit.reprojection_px["face"] < 1.5
    # R^sigma (weight 100) shrinks sigma a little; the direction and size are recovered.
    est, true = fit.params.sigma, truth.sigma
    assert np.dot(est, true) / (np.linalg.norm(est) * np.linalg.norm(true)) > 0.9
    # Without the face term the expression stays at the regulariser's zero.
    meas_nf = synthetic.synthetic_measurements(km, truth, INTR, groups=("body",))
    fit_nf, _, _ = _fit(km, meas_nf, truth.phi)
    assert np.abs(fit_nf.params.sigma).max() < 1e-6


def test_pof_term_resolves_depth(human, km):
    # Without POFs the 2D keypoints leave each limb's forward/backward flip free: depth
    # errors of the joints (relative to the root) grow; with them they stay small.
    no_pof = FitSettings(weights=Weights(pof_body=0.0, pof_hand=0.0))
    z_with, z_without = [], []
    for seed in SEEDS:
        truth = random_pose(human, seed, scale=0.4)
        meas = synthetic.synthetic_measurements(km, truth, INTR)
        a = km.joints(truth)
        for settings, out in ((FitSettings(), z_with), (no_pof, z_without)):
            fit, _, _ = _fit(km, meas, truth.phi, settings)
            b = km.joints(fit.params)
            out.append(np.abs((a[:, 2] - a[0, 2]) - (b[:, 2] - b[0, 2])).mean())
    assert np.mean(z_with) < 0.01
    assert np.mean(z_without) > 3 * np.mean(z_with), (z_with, z_without)


def test_warm_start_skips_cold_stages_and_tracks(human, km):
    truth = random_pose(human, 3)
    first, _, _ = _fit(km, synthetic.synthetic_measurements(km, truth, INTR), truth.phi)
    rng = np.random.default_rng(5)
    nxt = truth.replace(
        theta=truth.theta + rng.normal(size=truth.theta.shape) * 0.03, t=truth.t + 0.02
    )
    fit, _, warm = _fit(
        km, synthetic.synthetic_measurements(km, nxt, INTR), truth.phi, previous=first.params
    )
    assert warm and [s.name for s in fit.stages] == ["body", "feet", "face", "L_hand", "R_hand"]
    assert root_relative_errors(human, km, nxt, fit.params).mean() < 0.010


def test_lost_warm_start_falls_back_to_cold(human, km):
    truth = random_pose(human, 1)
    wrong = random_pose(human, 4).replace(t=np.array([1.5, -1.0, 6.0]))
    wrong = wrong.replace(theta=wrong.theta.copy())
    wrong.theta[0] = (0.0, np.pi, 0.0)  # turned round and far off: a cut in the video
    meas = synthetic.synthetic_measurements(km, truth, INTR)
    # Turned round, the warm start ends in a wrong minimum whose keypoints still fit well
    # (1.8 px): its objective, ten times the previous frame's, gives it away.
    fit, _, warm = _fit(km, meas, truth.phi, previous=wrong)
    assert warm and root_relative_errors(human, km, truth, fit.params).mean() > 0.010
    cold, _, _ = _fit(km, meas, truth.phi)
    fit, _, warm = _fit(km, meas, truth.phi, previous=wrong, previous_cost=total(cold))
    assert root_relative_errors(human, km, truth, fit.params).mean() < 0.010
    assert not warm


def test_weak_perspective_fits_a_distant_person(human, km):
    truth = random_pose(human, 3, depth=12.0)
    intr = (3000.0, 3000.0, 640.0, 360.0)
    meas = synthetic.synthetic_measurements(km, truth, intr)
    fit, problem, _ = fit_measurements(
        km, meas, intr, SIZE, truth.phi, FitSettings(projection="weak")
    )
    assert problem.projection == "weak" and fit.converged
    assert fit.reprojection_px["body"] < 3.0
    assert root_relative_errors(human, km, truth, fit.params).mean() < 0.03
    assert abs(fit.params.t[2] - truth.t[2]) < 0.5


def test_upper_body_only_legs_hang_down(human, km):
    truth = random_pose(human, 4)
    meas = synthetic.synthetic_measurements(km, truth, INTR)
    body = meas.keypoints["body"]
    conf = body.conf.copy()
    conf[[8, 9, 10, 11, 12, 13]] = 0.0  # hips, knees, ankles out of the picture
    pof_conf = meas.pofs["body"].conf.copy()
    pof_conf[6:12] = 0.0
    meas = type(meas)(
        {
            **meas.keypoints,
            "body": type(body)(body.uv, conf),
            "L_foot": type(body)(meas.keypoints["L_foot"].uv, np.zeros(3)),
            "R_foot": type(body)(meas.keypoints["R_foot"].uv, np.zeros(3)),
        },
        {**meas.pofs, "body": type(meas.pofs["body"])(meas.pofs["body"].dirs, pof_conf)},
    )
    fit, problem, _ = _fit(km, meas, truth.phi)
    assert problem.upper_body
    kp = fit.keypoints[km.slices["body"]]
    for hip, knee, ankle in ((8, 9, 10), (11, 12, 13)):
        for a, b in ((hip, knee), (knee, ankle)):
            d = (kp[b] - kp[a]) / np.linalg.norm(kp[b] - kp[a])
            assert d[1] > np.cos(np.deg2rad(15)), d  # within 15 degrees of straight down
    # The arms and head, relative to the neck (the pelvis itself is not seen).
    upper = [
        j
        for j in body_joints(human)
        if any(s in human.joint_names[j] for s in ("shoulder", "elbow", "wrist", "neck", "head"))
    ]
    neck = human.joint_names.index("neck")
    a, b = km.joints(truth), km.joints(fit.params)
    err = np.linalg.norm((a[upper] - a[neck]) - (b[upper] - b[neck]), axis=1)
    assert err.mean() < 0.03


def test_keypoints_outside_the_image_are_dropped(human, km):
    """A detector's guess beyond the border (here an ankle 150 px below it, confidence 1)
    must not pull the fit: it is no measurement of where the body projects."""
    truth = random_pose(human, 3)
    meas = synthetic.synthetic_measurements(km, truth, INTR)
    body = meas.keypoints["body"]
    uv = body.uv.copy()
    uv[13] = (uv[13, 0] + 80.0, SIZE[1] + 150.0)
    bad = type(meas)({**meas.keypoints, "body": type(body)(uv, body.conf)}, meas.pofs)
    fit, problem, _ = _fit(km, bad, truth.phi, FitSettings(upper_body="off"))
    assert problem.meas.keypoints["body"].conf[13] == 0.0
    assert np.count_nonzero(problem.meas.keypoints["body"].conf) == np.count_nonzero(body.conf) - 1
    assert root_relative_errors(human, km, truth, fit.params).mean() < 0.01


def test_ftol_is_the_stages_stopping_rule(human, km):
    truth = random_pose(human, 1)
    meas = synthetic.synthetic_measurements(
        km, truth, INTR, np.random.default_rng(1), noise_px=2.0, noise_deg=5.0
    )
    nfev = {}
    for ftol in (1e-8, 1e-2):
        fit, _, _ = _fit(km, meas, truth.phi, FitSettings(ftol=ftol))
        nfev[ftol] = sum(s.nfev for s in fit.stages)
    assert nfev[1e-2] < nfev[1e-8], nfev
    with pytest.raises(ValueError):
        FitSettings(ftol=0.0)
