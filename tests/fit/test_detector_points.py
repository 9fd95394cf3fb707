"""The detector's own keypoints on the model (monocap.fit.detector_points) in fit's 2D terms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from monocap.body import load_body_model
from monocap.body.model import BodyParams, KeypointGroup
from monocap.errors import UsageError
from monocap.fit import synthetic
from monocap.fit.detector_points import GROUPS, load_detector_points, write_detector_points
from monocap.fit.measurements import Keypoints2D, Measurements
from monocap.fit.model import KeypointModel
from monocap.fit.objective import build_problem, frame_residuals
from monocap.fit.solver import summarise

INTR = (1000.0, 1000.0, 640.0, 360.0)


@pytest.fixture(scope="module")
def model():
    return load_body_model()


def _shifted(model, group: str, k: int, vertex: int, weight: float) -> KeypointGroup:
    """The model's group with keypoint k moved part of the way to one rest vertex."""
    kp = model.keypoints[group]
    vw = np.where(kp.vertex_kp == k, kp.vertex_weight * (1 - weight), kp.vertex_weight)
    jw = np.where(kp.joint_kp == k, kp.joint_weight * (1 - weight), kp.joint_weight)
    return dataclasses.replace(
        kp,
        vertex_kp=np.r_[kp.vertex_kp, k],
        vertex_index=np.r_[kp.vertex_index, vertex],
        vertex_weight=np.r_[vw, weight],
        joint_weight=jw,
    )


def _pose(model) -> BodyParams:
    rng = np.random.default_rng(3)
    p = BodyParams.zeros(model)
    theta = p.theta.copy()
    theta[list(model.joint_groups["body"])] = (
        rng.normal(size=(len(model.joint_groups["body"]), 3)) * 0.15
    )
    return p.replace(theta=theta, t=np.array([0.05, 0.1, 3.2]))


def test_shipped_file_loads_for_the_default_model(model):
    det = load_detector_points(model)
    assert set(det) == set(GROUPS)
    km = KeypointModel(model, detector=det)
    p = _pose(model)
    canon = KeypointModel(model).keypoints(p)
    both = km.evaluate(p, km.layout((), translation=False)).points
    # The model's rows come first and unchanged; the detector's differ, by centimetres.
    assert np.allclose(both[: len(canon)], canon)
    rows = km.slices_2d["body"]
    off = np.linalg.norm(both[rows] - canon[km.slices["body"]], axis=1)
    assert 0 < off.max() < 0.1
    assert km.detector_digest is not None and KeypointModel(model).detector_digest is None


def test_detector_rows_enter_the_2d_term_with_an_exact_jacobian(model):
    vertex = int(np.argmin(np.abs(model.template[:, 1] - 0.0)))  # any vertex
    det = {"body": _shifted(model, "body", 9, vertex, 0.3)}
    km = KeypointModel(model, detector=det)
    truth = _pose(model)
    layout = km.layout(("body",), True)
    pts = km.evaluate(truth, layout).points
    uv = pts[km.slices_2d["body"], :2] / pts[km.slices_2d["body"], 2:] * 1000.0 + [640.0, 360.0]
    meas = Measurements({"body": Keypoints2D(uv, np.ones(len(uv)))}, {})
    problem = build_problem(meas, INTR, {}, (1280, 720), upper_body="off")
    x0 = layout.pack(truth)

    def term(x):
        p = layout.unpack(x, truth)
        return next(
            r
            for r in frame_residuals(problem, km.evaluate(p, layout), layout, p)
            if r.name == "body_2d"
        )

    assert np.allclose(term(x0).r, 0.0, atol=1e-9)  # detections = the detector's points
    plain = KeypointModel(model)
    res = frame_residuals(problem, plain.evaluate(truth, layout), layout, truth)
    assert np.abs(next(r for r in res if r.name == "body_2d").r).max() > 1.0
    h = 1e-6
    num = np.stack(
        [(term(x0 + h * e).r - term(x0 - h * e).r) / (2 * h) for e in np.eye(layout.size)], 1
    )
    assert np.allclose(term(x0).jac, num, atol=1e-4)
    # What fit writes stays the model's keypoints.
    fit = summarise(problem, km, truth, ())
    assert np.allclose(fit.keypoints, plain.keypoints(truth))


def test_fit_recovers_the_pose_from_detector_points(model):
    from monocap.fit.frame import FitSettings, fit_measurements

    det = load_detector_points(model)
    km = KeypointModel(model, detector=det)
    truth = _pose(model)
    view = dataclasses.replace(model, keypoints={**model.keypoints, **det})
    # The detector's keypoints in 2D, the model's part directions (POFs are the model's).
    seen = synthetic.synthetic_measurements(KeypointModel(view), truth, INTR)
    pofs = synthetic.synthetic_measurements(KeypointModel(model), truth, INTR).pofs
    meas = Measurements(seen.keypoints, pofs)
    settings = FitSettings(pose_prior="anatomical")
    with_det = fit_measurements(km, meas, INTR, (1280, 720), truth.phi, settings)[0]
    without = fit_measurements(KeypointModel(model), meas, INTR, (1280, 720), truth.phi, settings)[
        0
    ]
    err = np.linalg.norm(with_det.params.t - truth.t)
    # Fitted with the model's points the body stands further off (4.3 against 6.0 cm).
    assert err < 0.85 * np.linalg.norm(without.params.t - truth.t)
    assert err < 0.05


def test_file_for_another_model_is_ignored_and_a_bad_file_refused(model, tmp_path):
    det = load_detector_points(model)
    path = tmp_path / "d.npz"
    write_detector_points(path, dataclasses.replace(model, name="other"), det, {})
    assert load_detector_points(model, path) == {}
    bad = dict(det)
    bad["body"] = dataclasses.replace(det["body"], vertex_weight=det["body"].vertex_weight * 2)
    write_detector_points(path, model, bad, {})
    with pytest.raises(UsageError, match="summing to 1"):
        load_detector_points(model, path)
    path.write_bytes(b"not an npz")
    with pytest.raises(UsageError, match="cannot read"):
        load_detector_points(model, path)


def test_stage_objectives_use_the_detector_rows_as_the_stacked_terms(model):
    from monocap.fit.solver import default_stages, stacked, stage_objective

    km = KeypointModel(model, detector=load_detector_points(model))
    truth = _pose(model)
    rng = np.random.default_rng(4)
    meas = synthetic.synthetic_measurements(km, truth, INTR, rng, noise_px=2.0, noise_deg=5.0)
    problem = build_problem(meas, INTR, {}, (1280, 720), upper_body="off")
    start = truth.replace(t=truth.t + [0.02, -0.03, 0.2])
    for spec in default_stages(tuple(model.joint_groups), shape=True):
        layout = km.layout(
            spec.groups, spec.translation, spec.shape, spec.expression, spec.with_parents
        )
        r, jac = stage_objective(problem, km, layout, spec.torso_only, spec.palm_only, spec.terms)(
            start
        )
        mk = km.evaluate(start, layout)
        r0, jac0 = stacked(
            problem, mk, layout, start, spec.torso_only, spec.palm_only, include=spec.terms
        )
        np.testing.assert_allclose(r, r0, rtol=0, atol=1e-10, err_msg=spec.name)
        np.testing.assert_allclose(jac, jac0, rtol=0, atol=1e-10, err_msg=spec.name)
    # The body's 2D rows are the detector's: the model's rows would give other residuals.
    layout = km.layout(("body",), True)
    plain = KeypointModel(model)
    r_det, _ = stage_objective(problem, km, layout, include=("body_2d",))(start)
    r_mod, _ = stage_objective(problem, plain, layout, include=("body_2d",))(start)
    assert r_det.shape == r_mod.shape and np.abs(r_det - r_mod).max() > 0.5


def test_the_fit_records_the_points_its_2d_terms_compared(model):
    """``compared_keypoints``: the keypoints' layout, the detector's points on the body and
    feet rows (the 2D terms' targets), the model's elsewhere; absent without detector points."""
    from monocap.fit.stage import frame_record

    det = load_detector_points(model)
    km = KeypointModel(model, detector=det)
    truth = _pose(model)
    view = dataclasses.replace(model, keypoints={**model.keypoints, **det})
    meas = synthetic.synthetic_measurements(KeypointModel(view), truth, INTR)
    problem = build_problem(meas, INTR, model.prior, (1280, 720))
    fit = summarise(problem, km, truth, ())
    rec = frame_record(km, fit, problem, warm=False)
    got, own = rec["compared_keypoints"], rec["keypoints"]
    assert got.shape == own.shape
    view_points = KeypointModel(view, groups=km.groups).keypoints(truth)
    for g, rows in km.slices.items():
        if g in GROUPS:  # the detector's own points, as the 2D terms saw them
            np.testing.assert_allclose(got[rows], view_points[rows], atol=1e-5)
            assert np.abs(got[rows] - own[rows]).max() > 1e-3
        else:
            np.testing.assert_array_equal(got[rows], own[rows])
    plain = KeypointModel(model)
    assert "compared_keypoints" not in frame_record(
        plain, summarise(problem, plain, truth, ()), problem, False
    )
