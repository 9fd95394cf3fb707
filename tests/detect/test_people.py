"""The person axis of detect records: pack and unpack, and the one-person layout."""

import numpy as np
import pytest

from monocap.detect.people import PERSON_FIELDS, Lost, is_multi, pack, person_box, persons
from monocap.detect.record import FrameDetection


def _person(shift: float) -> dict[str, np.ndarray]:
    rec = FrameDetection.empty(people=3).to_record()
    rec["presence"] = np.float32(0.9)
    rec["body_landmarks"] = (np.arange(66, dtype=np.float32).reshape(33, 2) + shift).astype(
        np.float32
    )
    rec["body_landmarks_conf"] = np.ones(33, np.float32)
    return rec


def test_person_fields_are_the_record_minus_the_frame_fields():
    assert set(FrameDetection.empty().to_record()) - set(PERSON_FIELDS) == {"people"}


def test_pack_and_persons_round_trip():
    empty = FrameDetection.empty(people=3).to_record()
    people = [(2, _person(0.0)), (5, _person(100.0)), (9, _person(200.0))]
    rec = pack(people, empty, Lost.none(), 10)
    assert is_multi(rec) and rec["person_ids"].tolist() == [2, 5, 9]
    assert rec["extra_body_S"].shape == (2, *empty["body_S"].shape)
    assert rec["extra_body_S"].dtype == empty["body_S"].dtype
    assert int(rec["people"]) == 3 and int(rec["next_person_id"]) == 10
    back = persons(rec)
    assert [pid for pid, _ in back] == [2, 5, 9]
    for (_, a), (_, b) in zip(people, back, strict=True):
        for f in PERSON_FIELDS:
            np.testing.assert_array_equal(np.asarray(a[f]), np.asarray(b[f]))
    # The flat fields are the first person's: readers of one person see person 2.
    np.testing.assert_array_equal(rec["body_landmarks"], people[0][1]["body_landmarks"])
    assert person_box(back[1][1]).tolist() == [100.0, 101.0, 164.0, 165.0]


def test_empty_frame_and_one_person_layout():
    empty = FrameDetection.empty(people=0).to_record()
    rec = pack([], empty, Lost.none(), 4)
    assert persons(rec) == [] and float(rec["presence"]) == 0
    assert rec["extra_face_mesh"].shape == (0, 468, 2)
    one = _person(0.0)
    assert [pid for pid, _ in persons(one)] == [0]
    assert persons(empty) == []
    with pytest.raises(ValueError):
        pack([(3, one), (1, one)], empty, Lost.none(), 4)
