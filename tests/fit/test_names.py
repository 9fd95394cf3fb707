"""Group and term names are checked where they are declared, not silently dropped."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from monocap.body.model import validate
from monocap.errors import BadModelFile
from monocap.fit.model import KeypointModel
from monocap.fit.names import Term, terms
from monocap.fit.solver import StageSpec, default_stages
from monocap.skeleton import KEYPOINT_GROUPS, POF_GROUPS, Group


def test_a_misspelt_term_in_a_stage_raises():
    with pytest.raises(ValueError, match="unknown fit term names \\['body_2D'\\]"):
        StageSpec("s", ("root",), terms=("body_2D", "shape"))
    spec = StageSpec("s", ("root",), terms=("body_2d", "shape"))
    assert spec.terms == (Term.body_2d, Term.shape)


def test_every_default_stage_names_known_terms():
    for spec in default_stages(["root", "torso", "arms", "legs", "feet", "L_hand", "R_hand"]):
        assert spec.terms is None or terms(spec.terms) == spec.terms


def test_terms_are_their_names():
    assert Term.keypoints_2d("L_hand") == "L_hand_2d" and f"{Term.pof(Group.body)}" == "body_pof"
    assert str(Term.prior("R_hand")) == "R_hand_prior"
    assert np.asarray(sorted([Term.shape, Term.body_2d])).tolist() == ["body_2d", "shape"]
    with pytest.raises(ValueError, match="unknown keypoint group"):
        Term.keypoints_2d("left_hand")


def test_one_vocabulary_of_groups():
    assert [g.value for g in KEYPOINT_GROUPS] == [
        "body",
        "L_hand",
        "R_hand",
        "L_foot",
        "R_foot",
        "face",
    ]
    assert POF_GROUPS == (Group.body, Group.L_hand, Group.R_hand)
    assert [g for g in Group if g.is_hand] == [Group.L_hand, Group.R_hand]
    # The stored spelling of detect records' field prefixes (docs/format.md).
    assert Group.L_hand.record_prefix == "L_hand" and Group.face.record_prefix == "face"
    assert Group.L_foot.record_prefix == Group.R_foot.record_prefix == "feet"
    assert {"L_hand": 1}[Group.L_hand] == 1 and f"{Group.R_foot}" == "R_foot"


def test_a_misspelt_group_raises(human):
    with pytest.raises(ValueError, match="unknown keypoint group 'L_hnd'"):
        KeypointModel(human, ["body", "L_hnd"])
    bad = dataclasses.replace(human, prior={**human.prior, "hands": human.prior["body"]})
    with pytest.raises(BadModelFile, match="unknown group names"):
        validate(bad, "test")
