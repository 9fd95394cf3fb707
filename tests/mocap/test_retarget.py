"""Retargeting CMU-like clips (made here, tests/mocap/cmu_fake.py) onto the default body model."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from monocap.body import BodyParams, lbs, load_body_model, posed_joints
from monocap.errors import BadGroundTruth, UsageError
from monocap.mocap import glitches
from monocap.mocap.cmu import CMU_JOINTS
from monocap.mocap.motion import heading_rotation, retargeted_motion
from monocap.mocap.retarget import (
    CMU_TO_MODEL,
    load_retargeted,
    retarget_clip,
    save_retargeted,
)

sys.path.insert(0, str(Path(__file__).parent))
from cmu_fake import fake_clip, walking_clip


@pytest.fixture(scope="module")
def model():
    return load_body_model()


@pytest.fixture(scope="module")
def walk(model):
    clip = walking_clip(12)
    return clip, retarget_clip(model, clip)


def _dir(a, b):
    d = b - a
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def test_retargeted_limbs_follow_the_clip(model, walk):
    clip, rc = walk
    assert rc.theta.shape == (12, model.n_joints, 3) and rc.trans.shape == (12, 3)
    assert rc.fps == 24.0 and np.all(rc.valid)
    err = dict(zip(CMU_JOINTS, rc.mean_joint_error_mm(), strict=True))
    for joint in ("lForeArm", "lHand", "rHand", "lFoot", "rFoot", "lShin", "rShin"):
        assert err[joint] < 25.0, (joint, err[joint])
    assert np.isnan(err["lButtock"])
    # Bone directions (the motion itself) within a few degrees.
    cmu = {n: i for i, n in enumerate(CMU_JOINTS)}
    bones = [
        ("lThigh", "lShin", "upperleg01.L", "lowerleg01.L"),
        ("rShin", "rFoot", "lowerleg01.R", "foot.R"),
        ("lShldr", "lForeArm", "upperarm01.L", "lowerarm01.L"),
        ("rForeArm", "rHand", "lowerarm01.R", "wrist.R"),
        ("hip", "neck", "root", "neck01"),
    ]
    for f in range(rc.n_frames):
        params = BodyParams(rc.theta[f], rc.trans[f], rc.phi, np.zeros(model.n_expr))
        joints = posed_joints(model, params)
        for a, b, ma, mb in bones:
            want = CMU_TO_MODEL @ _dir(clip.positions[f, cmu[a]], clip.positions[f, cmu[b]])
            got = _dir(joints[model.joint(ma)], joints[model.joint(mb)])
            assert np.degrees(np.arccos(np.clip(want @ got, -1, 1))) < 8.0, (f, a)


def test_a_given_shape_and_a_frame_step(model, walk):
    clip, rc = walk
    again = retarget_clip(model, clip, phi=rc.phi, step=3)
    assert np.array_equal(again.frames, [0, 3, 6, 9]) and again.fps == 8.0
    assert np.array_equal(again.phi, rc.phi)
    assert np.allclose(again.trans, rc.trans[::3], atol=0.02)


def test_glitches_are_flagged():
    clip = walking_clip(8)
    pos, rot = clip.positions.copy(), clip.rotations.copy()
    assert not glitches.glitch_flags(pos, rot).any()
    pos[3, 8] += [0.0, 0.8, 0.0]  # a hand jumps for one frame
    rot[6, 16] = [0.0, 1.0, 0.0, 0.0]  # a foot flips
    pos[1, :, 1] -= 1.0  # the whole body below the floor
    pos[0, 4] = pos[0, 0] + [0.0, 0.2, 0.0]  # the head folded onto the hip
    flags = glitches.glitch_flags(pos, rot)
    assert flags[2] & glitches.JUMP and flags[3] & glitches.JUMP and flags[4] & glitches.JUMP
    assert flags[5] & glitches.SPIN and flags[6] & glitches.SPIN and flags[7] & glitches.SPIN
    assert flags[1] & glitches.BELOW_FLOOR and flags[0] & glitches.FOLDED
    assert glitches.describe(flags)["jump"] >= 3


def test_a_broken_clip_frame_is_flagged_poor_fit(model):
    clip = walking_clip(6)
    pos = clip.positions.copy()
    pos[3, 15] += [0.4, 0.0, 0.0]  # one knee 40 cm off its bones
    broken = type(clip)(**{**clip.__dict__, "positions": pos})
    rc = retarget_clip(model, broken, step=1)
    assert rc.flags[3] & glitches.POOR_FIT and not rc.flags[0]


def test_save_load_round_trip_and_bad_files(tmp_path, walk):
    _, rc = walk
    path = tmp_path / "c.npz"
    save_retargeted(path, rc)
    back = load_retargeted(path)
    assert back.name == rc.name and back.subject == rc.subject and back.fps == rc.fps
    assert np.allclose(back.theta, rc.theta, atol=1e-6)
    assert np.array_equal(back.flags, rc.flags)
    np.savez(tmp_path / "other.npz", kind=np.asarray("something"))
    with pytest.raises(BadGroundTruth):
        load_retargeted(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(BadGroundTruth):
        load_retargeted(tmp_path / "junk.npz")


def test_motion_for_another_shape_faces_the_camera_and_stands(model, walk):
    _, rc = walk
    phi = np.zeros(model.n_shape)
    phi[0] = -0.8  # a taller body (component 0 is stature, positive shorter): longer steps
    motion = retargeted_motion(model, rc, phi, n_frames=10, fps=24.0)
    assert motion.theta.shape == (10, model.n_joints, 3)
    root0 = lbs.rodrigues(motion.theta[:1, 0])[0]
    assert np.allclose(heading_rotation(root0), np.eye(3), atol=1e-6)
    # The clip walks 1.2 m/s; the taller body covers more ground over the same frames.
    travel = np.linalg.norm(motion.root_offset[-1, [0, 2]] - motion.root_offset[0, [0, 2]])
    clip_travel = np.linalg.norm(rc.trans[9, [0, 2]] - rc.trans[0, [0, 2]])
    assert travel > clip_travel
    with pytest.raises(UsageError):
        retargeted_motion(model, rc, phi, n_frames=40, fps=24.0)


def test_yawed_clip_retargets_its_heading(model):
    n = 3
    bend = np.zeros((n, len(CMU_JOINTS), 3))
    root = np.tile([0.0, 0.95, 0.0], (n, 1))
    clip = fake_clip(bend, root, np.full(n, np.pi / 2))
    rc = retarget_clip(model, clip)
    facing = lbs.rodrigues(rc.theta[:, 0]) @ np.array([0.0, 0.0, -1.0])
    # CMU +X after a quarter turn about +Y: the clip faces CMU +X, model +x.
    assert np.all(facing[:, 0] > 0.95)


def test_synth_renders_a_retargeted_clip(tmp_path, walk):
    from typer.testing import CliRunner

    from monocap.cli.app import app

    _, rc = walk
    save_retargeted(tmp_path / "clip.npz", rc)
    args = ["synth", str(tmp_path / "seq"), "--motion", str(tmp_path / "clip.npz")]
    res = CliRunner().invoke(app, [*args, "--frames", "4", "--fps", "12", "--size", "96x64"])
    assert res.exit_code == 0, res.output
    with np.load(tmp_path / "seq" / "gt.npz", allow_pickle=False) as gt:
        assert str(gt["motion"]) == f"cmu:{rc.name}" and gt["theta"].shape[0] == 4
        # Every other clip frame at 12 fps: the knees bend as the clip's do.
        knee = list(gt["joint_names"]).index("lowerleg01.L")
        assert np.allclose(gt["theta"][:, knee], rc.theta[::2, knee][:4], atol=1e-5)
    res = CliRunner().invoke(app, [*args, "--frames", "40", "--force"])
    assert res.exit_code == 2  # longer than the clip
    (tmp_path / "bad.npz").write_bytes(b"junk")
    bad = ["synth", str(tmp_path / "b"), "--motion", str(tmp_path / "bad.npz")]
    assert CliRunner().invoke(app, bad).exit_code == 15  # BadGroundTruth
