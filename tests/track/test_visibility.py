"""The occlusion rule: a keypoint of a person behind another, on the nearer one's limbs or
claimed by it, is missing; parts with an occluded end lose their orientation."""

import numpy as np

from monocap.detect.people import Lost, pack
from monocap.detect.record import FrameDetection
from monocap.track.visibility import is_nearer, keypoint_box, occluded, visible, visible_person

# A standing stick figure: (x, y) of the 18 body keypoints as fractions of its height.
_FIGURE = np.array(
    [
        (0, 0.05),
        (0, 0.15),
        (-0.1, 0.17),
        (-0.15, 0.32),
        (-0.17, 0.45),
        (0.1, 0.17),
        (0.15, 0.32),
        (0.17, 0.45),
        (-0.07, 0.5),
        (-0.08, 0.72),
        (-0.08, 0.95),
        (0.07, 0.5),
        (0.08, 0.72),
        (0.08, 0.95),
        (-0.02, 0.03),
        (0.02, 0.03),
        (-0.04, 0.04),
        (0.04, 0.04),
    ]
)


def _person(x0: float, y0: float, height: float) -> dict[str, np.ndarray]:
    """A standing person, head top at (x0, y0), its right hand held out sideways."""
    rec = FrameDetection.empty(people=2).to_record()
    rec["body_xy"] = (np.array([x0, y0]) + height * _FIGURE).astype(np.float32)
    rec["body_xy"][4] = (x0 + 0.3 * height, y0 + 0.4 * height)
    rec["body_conf"] = np.ones(18, np.float32)
    rec["body_dir_conf"] = np.ones(17, np.float32)
    rec["presence"] = np.float32(0.9)
    return rec


def test_nearer_is_the_lower_bottom_then_the_taller_box():
    assert is_nearer(np.array([0, 0, 10, 200.0]), np.array([0, 0, 10, 150.0]))
    assert not is_nearer(np.array([0, 0, 10, 150.0]), np.array([0, 0, 10, 200.0]))
    # Level bottoms: the taller one.
    assert is_nearer(np.array([0, 0, 10, 200.0]), np.array([0, 60, 10, 201.0]))


def test_a_hand_inside_the_nearer_person_is_missing_and_its_parts_too():
    far = _person(100, 50, 100)  # bottom 145
    near = _person(160, 20, 200)  # bottom 210: nearer
    far["body_xy"][4] = (165, 90)  # the far person's hand reaches behind the near one
    masks = occluded([far, near])
    assert masks[0]["body_conf"].tolist() == [k == 4 for k in range(18)]
    assert not masks[1]["body_conf"].any()  # nobody hides the nearer one
    out = visible([far, near])
    assert out[0]["body_conf"][4] == 0 and out[0]["body_conf"][3] == 1
    np.testing.assert_array_equal(out[1]["body_conf"], near["body_conf"])
    assert far["body_conf"][4] == 1  # the input is not changed
    from monocap import skeleton

    parts = skeleton.parts_array(skeleton.BODY_PARTS)
    touching = (parts == 4).any(axis=1)
    np.testing.assert_array_equal(out[0]["body_dir_conf"] == 0, touching)


def test_a_point_both_detections_claim_goes_to_the_nearer_person():
    far = _person(100, 50, 100)
    near = _person(300, 20, 200)  # apart: the boxes do not overlap
    # The near one's hand crop found a hand on the far person, who has a hand there too.
    near["R_hand_xy"][:] = (140, 70)
    near["R_hand_conf"][:] = 1
    far["L_hand_xy"][:] = (170, 95)
    far["L_hand_xy"][5] = (140.5, 70.5)
    far["L_hand_conf"][:] = 1
    masks = occluded([far, near])
    assert np.flatnonzero(masks[0]["L_hand_conf"]).tolist() == [5]
    assert not masks[0]["body_conf"].any()


def test_a_person_inside_a_kicking_persons_box_but_off_its_limbs_is_seen():
    # The near one kicks a leg out sideways: its box holds the far person, its limbs do not.
    near = _person(100, 20, 200)
    near["body_xy"][9] = (200, 150)  # R_knee out
    near["body_xy"][10] = (330, 190)  # R_ankle far out
    far = _person(250, 40, 100)  # standing between the near one's body and its foot
    box = keypoint_box(near)
    assert box[0] <= 250 <= box[2] and box[1] <= 43 and 140 <= box[3]
    masks = occluded([far, near])
    assert not masks[0]["body_conf"].any()
    # ... but the far one's knee right on the kicking shin is hidden.
    far["body_xy"][12] = (265, 170)
    assert np.flatnonzero(occluded([far, near])[0]["body_conf"]).tolist() == [12]


def test_people_apart_hide_nothing_and_a_record_round_trips():
    a, b = _person(100, 50, 100), _person(400, 20, 200)
    assert np.allclose(keypoint_box(a), [85, 53, 130, 145])
    assert not any(m.any() for masks in occluded([a, b]) for m in masks.values())
    empty = FrameDetection.empty(people=2).to_record()
    rec = pack([(2, a), (5, b)], empty, Lost.none(), 6)
    np.testing.assert_array_equal(visible_person(rec, 5)["body_xy"], b["body_xy"])
    assert visible_person(rec, 3) is None and visible_person(None, 2) is None
    # A one-person record is person 0, unchanged.
    assert visible_person(a, 0)["body_xy"] is not None and visible_person(a, 1) is None
