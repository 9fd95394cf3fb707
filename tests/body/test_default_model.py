"""The shipped default model: shape, keypoints, fidelity on stored Anny cases, prior signs."""

from pathlib import Path

import numpy as np
import pytest

from monocap import skeleton
from monocap.body import (
    BodyParams,
    JacobianPlan,
    free_layout,
    load_body_model,
    point_set,
    points_and_jacobian,
    points_forward,
    posed_joints,
    skin_mesh,
)
from monocap.fit.terms import gaussian_prior

REFERENCE = Path(__file__).parent / "data" / "anny_reference.npz"
GROUPS = ["body", "L_hand", "R_hand", "L_foot", "R_foot", "face"]


@pytest.fixture(scope="module")
def model():
    return load_body_model()


def test_sizes_and_names(model):
    assert model.n_vertices == 13718 and model.n_joints == 104
    assert model.n_shape == 30 and model.n_expr == 52
    assert model.expr_names[0] == "browDownLeft" and "tongueOut" in model.expr_names
    assert model.faces.shape[1] == 3 and model.uv_faces.shape == model.faces.shape
    assert model.uv.min() >= 0.0 and model.uv.max() <= 1.0
    assert model.keypoints["body"].names == skeleton.BODY_KEYPOINTS
    assert model.keypoints["L_hand"].names == skeleton.hand_keypoint_names("L")
    assert model.keypoints["R_foot"].names == skeleton.FOOT_KEYPOINTS
    assert model.keypoints["face"].names == skeleton.FACE_KEYPOINTS
    assert len(model.joint_groups["body"]) == 23
    assert len(model.joint_groups["L_hand"]) == len(model.joint_groups["R_hand"]) == 19
    assert np.allclose(model.skin_weight.sum(axis=1), 1.0, atol=1e-5)


def test_model_frame_and_symmetry(model):
    pts = points_forward(model, BodyParams.zeros(model), point_set(model, GROUPS))
    body = dict(zip(skeleton.BODY_KEYPOINTS, pts[:18], strict=True))
    assert body["nose"][1] < body["neck"][1] < body["L_hip"][1] < body["L_ankle"][1]  # y down
    assert body["L_shoulder"][0] > 0 > body["R_shoulder"][0]  # x = subject's left
    assert body["nose"][2] < body["L_ear"][2]  # facing -z
    # Left and right keypoints mirror each other in x (Anny's template is symmetric).
    left = point_set(model, ["L_hand", "L_foot"])
    right = point_set(model, ["R_hand", "R_foot"])
    zero = BodyParams.zeros(model)
    lp, rp = points_forward(model, zero, left), points_forward(model, zero, right)
    assert np.allclose(lp * [-1, 1, 1], rp, atol=1e-4)


def test_zero_pose_is_template(model):
    assert np.allclose(skin_mesh(model, BodyParams.zeros(model)), model.template)


def test_reproduces_stored_anny_cases(model):
    with np.load(REFERENCE, allow_pickle=False) as ref:
        idx, n_tmpl = ref["vertex_index"], int(ref["n_template_cases"])
        for b in range(len(ref["theta"])):
            params = BodyParams(
                theta=ref["theta"][b], t=ref["t"][b], phi=ref["phi"][b], sigma=ref["sigma"][b]
            )
            err = np.linalg.norm(skin_mesh(model, params)[idx] - ref["vertices"][b], axis=1)
            # Template cases within 1 mm (float32 storage); random phenotypes within the
            # shape space's truncation error, 2 mm as measured by the build.
            assert err.max() < (1e-3 if b < n_tmpl else 2.5e-3), (b, err.max())


def test_jacobian_of_default_model(model):
    rng = np.random.default_rng(4)
    params = BodyParams(
        theta=rng.normal(size=(104, 3)) * 0.3,
        t=np.array([0.1, 0.0, 3.0]),
        phi=rng.normal(size=30),
        sigma=rng.random(52) * 0.5,
    )
    pset = point_set(model, GROUPS)
    layout = free_layout(model, ("body", "L_hand"), shape=5, expression=8)
    _, jac = points_and_jacobian(model, params, JacobianPlan.build(model, pset, layout))
    x0 = layout.pack(params)
    h = 1e-6
    cols = rng.choice(layout.size, 40, replace=False)
    for i in cols:
        d = np.zeros_like(x0)
        d[i] = h
        num = (
            points_forward(model, layout.unpack(x0 + d, params), pset)
            - points_forward(model, layout.unpack(x0 - d, params), pset)
        ) / (2 * h)
        assert np.allclose(jac[:, :, i], num, atol=1e-6), i


def _bend(model, joint: str, axis: int, angle: float, point: str) -> np.ndarray:
    """How a named body/hand keypoint moves when ``joint`` turns about a frame axis."""
    j = model.joint(joint)
    theta = np.zeros((model.n_joints, 3))
    theta[j] = model.limit_frames[j][:, axis] * angle
    pset = point_set(model, ["body", "L_hand", "R_hand"])
    k = pset.names.index(point)
    zero = BodyParams.zeros(model)
    return (
        points_forward(model, zero.replace(theta=theta), pset)[k]
        - points_forward(model, zero, pset)[k]
    )


def test_prior_signs_match_anatomy(model):
    flex = 1
    # Positive-in-range moves: knee flexion sends the ankle back (+z), elbow and hip flexion
    # (negative angles) send the wrist and knee forward (-z), spine flexion bends forward.
    assert _bend(model, "lowerleg01.L", flex, 0.8, "L_ankle")[2] > 0.05
    assert _bend(model, "lowerarm01.L", flex, -0.8, "L_wrist")[2] < -0.05
    assert _bend(model, "upperleg01.L", flex, -0.8, "L_knee")[2] < -0.05
    assert _bend(model, "spine03", flex, 0.3, "nose")[2] < -0.02
    # Finger flexion moves the fingertip towards the palm.
    j = model.joint("finger3-2.L")
    palm = np.cross(model.limit_frames[j][:, 0], model.limit_frames[j][:, 1]) * -1
    move = _bend(model, "finger3-2.L", flex, 0.8, "L_middle4")
    assert move @ palm > 0.005
    # Abduction of the left hip moves the knee outwards (+x); the right side is mirrored
    # (its abduction range is negated), so a negative angle moves the right knee to -x.
    assert _bend(model, "upperleg01.L", 2, 0.4, "L_knee")[0] > 0.02
    assert _bend(model, "upperleg01.R", 2, -0.4, "R_knee")[0] < -0.02
    assert _bend(model, "lowerleg01.R", flex, 0.8, "R_ankle")[2] > 0.05
    hip_l, hip_r = model.joint("upperleg01.L"), model.joint("upperleg01.R")
    assert np.allclose(model.limit_lower[hip_r, 2], -model.limit_upper[hip_l, 2])


def test_prior_zero_at_rest_and_ranges_hold_the_rest_pose(model):
    zero = np.zeros((model.n_joints, 3))
    for name in ("body", "L_hand", "R_hand"):
        block = model.prior[name]
        x = zero[block.joints].reshape(-1)
        res = gaussian_prior(name, x, np.eye(len(x)), block.mu, block.A, 1.0)
        assert np.allclose(res.r, 0.0) and res.jac.shape == (3 * len(block.joints),) * 2
    # The stored ranges (the synthetic motions keep to them) contain the rest pose, and a
    # hyperextended knee leaves them.
    assert np.all(model.limit_lower <= 0.0) and np.all(model.limit_upper >= 0.0)
    knee = model.joint("lowerleg01.R")
    local = model.limit_frames[knee].T @ (model.limit_frames[knee][:, 1] * -0.5)
    assert local[1] < model.limit_lower[knee, 1]


def test_posed_keypoints_follow_joints(model):
    rng = np.random.default_rng(0)
    params = BodyParams.zeros(model).replace(
        theta=rng.normal(size=(104, 3)) * 0.2, t=np.array([0.0, 0.0, 2.5])
    )
    pts = points_forward(model, params, point_set(model, ["body"]))
    joints = posed_joints(model, params)
    assert np.allclose(pts[4], joints[model.joint("wrist.R")])
    assert np.allclose(
        pts[1], 0.5 * (joints[model.joint("upperarm01.L")] + joints[model.joint("upperarm01.R")])
    )
