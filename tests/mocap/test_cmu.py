"""The CMU reader on a small file made here, and the fixed subject split."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.errors import BadGroundTruth
from monocap.mocap.cmu import CMU_JOINTS, CMU_PARENTS, load_clip, parse_clip_name
from monocap.mocap.split import TEST_SUBJECTS, VALIDATION_SUBJECTS, Split, split_of, subjects_in


def test_split_sides_are_disjoint_and_named():
    assert not set(TEST_SUBJECTS) & set(VALIDATION_SUBJECTS)
    assert split_of("1") is Split.TEST and split_of("001") is Split.TEST
    assert split_of("035") is Split.VALIDATION
    assert split_of("002") is Split.TRAIN
    assert subjects_in(Split.TEST, ["001", "002", "010"]) == ["001", "010"]


def test_parse_clip_name():
    assert parse_clip_name("7_1") == ("007", "07_01")
    assert parse_clip_name("102_01") == ("102", "102_01")
    with pytest.raises(BadGroundTruth):
        parse_clip_name("walk")


def test_load_clip_adds_the_root(tmp_path):
    f, j = 5, len(CMU_JOINTS)
    rel = np.random.default_rng(0).normal(size=(2 * f, j, 3)).astype(np.float16)
    rel[:, 0] = 0
    root = np.arange(2 * f * 3, dtype=np.float32).reshape(2 * f, 3)
    q = np.zeros((2 * f, j, 4), np.float16)
    q[..., 0] = 1
    np.savez(
        tmp_path / "007.npz",
        joint_names=np.array(CMU_JOINTS),
        parents=np.array(CMU_PARENTS),
        rest_positions=np.zeros((j, 3), np.float32),
        rest_rotations=np.tile(np.array([1, 0, 0, 0], np.float32), (j, 1)),
        limb_lengths=np.ones(j, np.float32),
        clip_names=np.array(["07_01", "07_02"]),
        clip_starts=np.array([0, f, 2 * f]),
        clip_first_fbx_frame=np.array([1, 1]),
        fps=np.float64(24),
        root=root,
        positions=rel,
        rotations=q,
    )
    clip = load_clip(tmp_path, "7_2")
    assert clip.name == "07_02" and clip.subject == "007" and clip.fps == 24
    np.testing.assert_allclose(clip.positions, rel[f:].astype(float) + root[f:, None])
    with pytest.raises(BadGroundTruth):
        load_clip(tmp_path, "7_3")
    with pytest.raises(BadGroundTruth):
        load_clip(tmp_path, "8_1")
