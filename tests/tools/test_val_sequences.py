"""tools/val_sequences.py: the plan stays on validation subjects and distinct labels, and
scoring an unprepared folder fails with a message."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))

import val_sequences  # noqa: E402


def test_labels_are_distinct():
    labels = [val_sequences.label_of(k, v, s, fr) for k, v, s, _, fr in val_sequences.VAL_PLAN]
    assert len(set(labels)) == len(labels)
    assert "reach-front-upper-360p" in labels


def test_score_without_prepare_fails_clearly(tmp_path):
    with pytest.raises(SystemExit, match="no prepared sequences"):
        val_sequences.main(["score", str(tmp_path), "--name", "x", "--", "--pof-source", "lifter"])
