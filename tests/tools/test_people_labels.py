"""tools/people_labels.py: a keypoint on the nearer person's body is flagged hidden, and an
annotation is the COCO body of the standard 18 keypoints."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import people_labels

from monocap.evaluate.groundtruth import INDEX, coco_annotation_to_standard
from monocap.skeleton import BODY_KEYPOINTS


def _standing(x: float) -> np.ndarray:
    """18 body keypoints of a person 300 px tall on column ``x`` (a vertical line)."""
    return np.stack([np.full(18, x), np.linspace(100, 400, 18)], axis=1)


def test_hidden_only_on_the_nearer_body() -> None:
    me, other = _standing(200), _standing(205)
    far, near = np.full(18, 5.0), np.full(18, 3.0)
    assert people_labels.hidden(me, far, other, near).all()
    assert not people_labels.hidden(me, near, other, far).any()  # I am in front
    assert not people_labels.hidden(_standing(400), far, other, near).any()  # beside


def test_annotation_round_trips_through_the_coco_reader() -> None:
    xy = np.stack([np.arange(18) * 10.0, np.arange(18) * 5.0 + 100], axis=1)
    flag = np.full(18, 2)
    flag[BODY_KEYPOINTS.index("L_knee")] = 1
    flag[BODY_KEYPOINTS.index("nose")] = 0
    ann = people_labels.annotation(7, 3, 2, xy, flag, 4.2)
    assert ann["person"] == 2 and ann["image_id"] == 3 and ann["num_keypoints"] == 16
    pts, flags = coco_annotation_to_standard(ann)
    k = BODY_KEYPOINTS.index("R_elbow")
    np.testing.assert_allclose(pts[INDEX["body/R_elbow"]], xy[k])
    assert flags[INDEX["body/L_knee"]] == 1 and flags[INDEX["body/nose"]] == 0
