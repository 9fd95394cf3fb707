"""BVH: parsing, and retargeting onto the model with the rest-pose correction."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from monocap.body import rest_joints
from monocap.errors import BadGroundTruth
from monocap.evaluate.bvh import BVH_TO_MODEL, parse_bvh, retarget

CHAIN = [
    ("Hips", "root"),
    ("LeftUpLeg", "upperleg01.L"),
    ("LeftLeg", "lowerleg01.L"),
    ("LeftFoot", "foot.L"),
]


def bvh_text(model, frames: list[list[float]]) -> str:
    """A BVH leg chain whose rest pose is the model's (offsets in centimetres, BVH axes)."""
    rest = rest_joints(model, np.zeros(model.n_shape)) @ BVH_TO_MODEL.T * 100.0
    ids = [model.joint(m) for _, m in CHAIN]
    lines = ["HIERARCHY"]
    for depth, (name, _) in enumerate(CHAIN):
        off = rest[ids[0]] if depth == 0 else rest[ids[depth]] - rest[ids[depth - 1]]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = (
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            if depth == 0
            else "3 Zrotation Xrotation Yrotation"
        )
        lines.append(f"{pad}  CHANNELS {chans}")
    lines.append("  " * len(CHAIN) + "End Site { OFFSET 0 -5 10 }")
    lines += ["  " * d + "}" for d in reversed(range(len(CHAIN)))]
    lines += ["MOTION", f"Frames: {len(frames)}", "Frame Time: 0.0333333"]
    lines += [" ".join(f"{v:g}" for v in row) for row in frames]
    return "\n".join(lines)


def test_parse(model):
    text = bvh_text(model, [[0.0] * 15, [1.0] * 15])
    bvh = parse_bvh(text)
    assert bvh.names == ("Hips", "LeftUpLeg", "LeftLeg", "LeftFoot")
    assert bvh.parents.tolist() == [-1, 0, 1, 2]
    assert bvh.values.shape == (2, 15)
    assert bvh.frame_time == pytest.approx(1 / 30, rel=1e-4)


def test_matching_rest_pose_and_a_bent_knee(model):
    knee = [0.0] * 6 + [0.0] * 3 + [0.0, 30.0, 0.0] + [0.0] * 3  # LeftLeg Xrotation 30
    moved = [10.0, 0.0, 0.0] + [0.0] * 12  # root 10 cm along BVH x
    bvh = parse_bvh(bvh_text(model, [[0.0] * 15, knee, moved]))
    mapping = {b: m for b, m in CHAIN}
    motion = retarget(model, bvh, mapping, 3, 30.0)
    np.testing.assert_allclose(motion.theta[0], 0.0, atol=1e-6)  # same rest pose: no turn
    # A turn about BVH x is a turn about model x (x is the subject's left in both).
    expected = np.zeros((model.n_joints, 3))
    expected[model.joint("lowerleg01.L")] = [np.radians(30.0), 0.0, 0.0]
    np.testing.assert_allclose(motion.theta[1], expected, atol=1e-6)
    # Centimetres to metres from the leg length: 10 cm -> 0.1 m.
    np.testing.assert_allclose(motion.root_offset[2], [0.1, 0.0, 0.0], atol=1e-6)


def test_rest_pose_difference_is_corrected(model):
    # The BVH leg points straight forward at rest; the model's points down. A BVH frame that
    # swings it down (about +90 degrees about x, in BVH axes) is the model's rest.
    rest = rest_joints(model, np.zeros(model.n_shape)) @ BVH_TO_MODEL.T * 100.0
    text = bvh_text(model, [[0.0] * 15])
    hip, knee = rest[model.joint("upperleg01.L")], rest[model.joint("lowerleg01.L")]
    length = np.linalg.norm(knee - hip)
    down = knee - hip
    fwd = f"{down[0]:.6f} {down[1]:.6f} {down[2]:.6f}"
    text = text.replace(f"OFFSET {fwd}", f"OFFSET 0 0 {length:.6f}", 1)
    bvh = parse_bvh(text)
    angle = np.degrees(np.arctan2(-down[1], down[2]))  # from +z (forward) to the rest leg
    row = [0.0] * 6 + [0.0, angle, 0.0] + [0.0] * 6
    bvh = parse_bvh(text.rsplit("\n", 1)[0] + "\n" + " ".join(f"{v:g}" for v in row))
    motion = retarget(model, bvh, dict(CHAIN), 1, 30.0)
    # The model's thigh points where the BVH's does (the correction maps rest directions).
    a = np.radians(angle)
    bvh_dir = BVH_TO_MODEL @ np.array([0.0, -np.sin(a), np.cos(a)])
    rest_m = rest_joints(model, np.zeros(model.n_shape))
    d_model = rest_m[model.joint("lowerleg01.L")] - rest_m[model.joint("upperleg01.L")]
    rot = cv2.Rodrigues(motion.theta[0, model.joint("upperleg01.L")])[0]
    posed = rot @ d_model / np.linalg.norm(d_model)
    assert np.degrees(np.arccos(np.clip(posed @ bvh_dir, -1, 1))) < 0.1


def test_malformed_bvh():
    with pytest.raises(BadGroundTruth):
        parse_bvh("HIERARCHY ROOT Hips { OFFSET 0 0")
    with pytest.raises(BadGroundTruth):
        parse_bvh("nothing here")
