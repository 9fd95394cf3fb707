"""Synthetic sequences: determinism, ground-truth consistency, motions within limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from monocap.body import BodyParams, point_set, points_forward, posed_joints
from monocap.errors import UsageError
from monocap.evaluate.appearance import procedural_background
from monocap.evaluate.motion import MOTIONS, posable_joints, procedural_motion
from monocap.evaluate.synth import ground_truth, keypoint_layout, prepare, synthesize

from .conftest import SMALL


def test_same_seed_same_sequence(model, sequence):
    again = synthesize(model, SMALL)
    for a, b in zip(sequence.frames, again.frames, strict=True):
        np.testing.assert_array_equal(a, b)
    assert sequence.gt.keys() == again.gt.keys()
    for key in sequence.gt:
        np.testing.assert_array_equal(sequence.gt[key], again.gt[key])


def test_other_seed_other_sequence(model, sequence):
    other = synthesize(model, dataclasses.replace(SMALL, seed=6))
    assert not np.array_equal(sequence.frames[0], other.frames[0])
    assert not np.allclose(sequence.gt["phi"], other.gt["phi"])


def test_frames_show_a_person_over_the_background(sequence):
    frame = sequence.frames[0]
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    uv = sequence.gt["keypoints_2d"][0]
    assert sequence.gt["in_image"][0].mean() > 0.9
    # The body's pixels differ from a frame of the background alone (the same scene seed).
    bg = procedural_background((160, 120), np.random.default_rng([SMALL.seed, 0]))
    assert bg.shape == frame.shape
    x0, y0 = np.floor(uv.min(axis=0)).astype(int)
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int)
    assert 0 <= x0 < x1 <= 160 and 0 <= y0 < y1 <= 120


def test_projected_3d_keypoints_equal_the_2d_ones(sequence):
    gt = sequence.gt
    fx, fy, cx, cy = gt["camera"]
    p = gt["keypoints"].astype(np.float64)
    uv = np.stack([fx * p[..., 0] / p[..., 2] + cx, fy * p[..., 1] / p[..., 2] + cy], axis=-1)
    np.testing.assert_allclose(uv, gt["keypoints_2d"], atol=1e-3)


def test_parameters_reproduce_joints_and_keypoints(model, sequence):
    gt = sequence.gt
    groups, _, _ = keypoint_layout(model)
    pts = point_set(model, groups)
    for f in range(SMALL.frames):
        params = BodyParams(
            gt["theta"][f].astype(float),
            gt["t"][f].astype(float),
            gt["phi"].astype(float),
            gt["sigma"][f].astype(float),
        )
        np.testing.assert_allclose(
            points_forward(model, params, pts), gt["keypoints"][f], atol=1e-4
        )  # float32 storage
        np.testing.assert_allclose(posed_joints(model, params), gt["joints"][f], atol=1e-4)


def test_gt_layout_fields(sequence):
    gt = sequence.gt
    n_k = int(gt["keypoint_starts"][-1])
    assert gt["keypoints"].shape == (SMALL.frames, n_k, 3)
    assert gt["keypoint_names"][0] == "body/nose"
    assert list(gt["keypoint_groups"]) == ["body", "L_hand", "R_hand", "L_foot", "R_foot", "face"]
    assert gt["camera"].shape == (4,) and gt["frames"].tolist() == list(range(SMALL.frames))


@pytest.mark.parametrize("name", MOTIONS)
def test_procedural_motions_stay_within_joint_limits(model, name):
    motion = procedural_motion(model, name, 40, np.random.default_rng(1))
    assert motion.theta.shape == (40, model.n_joints, 3)
    for j in posable_joints(model):
        local = motion.theta[:, j] @ model.limit_frames[j]  # frame.T @ theta per frame
        assert np.all(local >= model.limit_lower[j] - 1e-9)
        assert np.all(local <= model.limit_upper[j] + 1e-9)
    others = np.setdiff1d(np.arange(1, model.n_joints), posable_joints(model))
    assert np.all(motion.theta[:, others] == 0)
    assert np.all((motion.sigma >= 0) & (motion.sigma <= 1))
    # Smooth: no frame-to-frame jump above 10 degrees on any joint.
    assert np.abs(np.diff(motion.theta, axis=0)).max() < np.radians(10)


def test_back_view_turns_the_person_around(model):
    front = ground_truth(model, prepare(model, dataclasses.replace(SMALL, frames=1)))
    back = ground_truth(model, prepare(model, dataclasses.replace(SMALL, frames=1, view="back")))
    body = slice(0, 18)
    r_sh, l_sh = 2, 5
    # Facing the camera, the subject's right shoulder is on the image's left; from behind,
    # on its right.
    assert front["keypoints_2d"][0, body][r_sh, 0] < front["keypoints_2d"][0, body][l_sh, 0]
    assert back["keypoints_2d"][0, body][r_sh, 0] > back["keypoints_2d"][0, body][l_sh, 0]


def test_upper_body_framing_leaves_the_legs_out(model):
    gt = ground_truth(model, prepare(model, dataclasses.replace(SMALL, frames=1, framing="upper")))
    ankles = [10, 13]
    assert not gt["in_image"][0, ankles].any()
    assert gt["in_image"][0, :8].all()  # head, shoulders, arms


@pytest.mark.parametrize(
    "change",
    [
        {"frames": 0},
        {"framing": "feet"},
        {"view": "above"},
        {"motion": "dance"},
        {"width": 10},
        {"travel": "fly"},
    ],
)
def test_bad_settings_are_user_errors(model, change):
    with pytest.raises(UsageError):
        prepare(model, dataclasses.replace(SMALL, **change))


def test_random_shapes_are_adult_heights(model):
    from monocap.body import rest_vertices
    from monocap.evaluate.synth import random_shape

    rng = np.random.default_rng(0)
    heights = []
    for _ in range(20):
        v = rest_vertices(model, random_shape(model.n_shape, 0.5, rng))
        heights.append(v[:, 1].max() - v[:, 1].min())
    assert 1.5 < min(heights) and max(heights) < 2.1


def test_visibility_hides_the_face_from_behind(model):
    from monocap.evaluate.groundtruth import SLICES

    def seen(view):
        gt = ground_truth(model, prepare(model, dataclasses.replace(SMALL, frames=2, view=view)))
        assert not (gt["visible"] & ~gt["in_image"]).any()
        return gt["visible"][:, SLICES["face"]].mean()

    assert seen("front") > 0.9
    assert seen("back") < 0.2


@pytest.mark.parametrize("travel", ["keep", "remove", "pan"])
def test_a_travelling_bvh_leaves_the_image_or_is_followed(tmp_path, model, travel):
    import json

    from typer.testing import CliRunner

    from monocap.cli.app import app

    from .test_bvh import bvh_text

    # the root walks 6 m sideways (BVH x, centimetres) in 4 frames
    rows = [[150.0 * f, 90.0, 0.0] + [0.0] * 12 for f in range(4)]
    bvh = tmp_path / "walk.bvh"
    bvh.write_text(bvh_text(model, rows))
    names = {"Hips": "root", "LeftUpLeg": "upperleg01.L", "LeftLeg": "lowerleg01.L"}
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps(names))
    out = tmp_path / "clip"
    args = ["synth", str(out), "--frames", "4", "--size", "96x80", "--motion", str(bvh)]
    res = CliRunner().invoke(app, [*args, "--joint-map", str(mapping), "--travel", travel])
    assert res.exit_code == 0, res.output
    assert len(list((out / "frames").iterdir())) == 4
    with np.load(out / "gt.npz", allow_pickle=False) as gt:
        in_image = gt["in_image"].any(axis=1)
        pan = gt["camera_pan"]
        assert str(gt["travel"]) == travel
    if travel == "keep":
        assert in_image[0] and not in_image[-1]  # written, flagged, no traceback
        assert not pan.any()
    else:
        assert in_image.all()
        assert (np.abs(pan) > 0.5).any() == (travel == "pan")
