"""ID switches, fragmentation and track jumps on small made-up tracks; the committed labels."""

from pathlib import Path

import numpy as np
import pytest

from monocap.errors import BadGroundTruth
from monocap.track.identity import (
    Labels,
    box_iou,
    load_labels,
    match_frame,
    score,
    unlabelled_tracks,
)

DATA = Path(__file__).parents[1] / "data" / "identity"
A = np.array([0.0, 0.0, 100.0, 200.0])
B = np.array([300.0, 0.0, 400.0, 200.0])


def _labels(n: int) -> Labels:
    return Labels("x", (1, 2), {f: {1: A, 2: B} for f in range(n)})


def test_iou_and_matching():
    assert box_iou(A, A) == pytest.approx(1.0)
    assert box_iou(A, B) == 0.0
    assert box_iou(A, A + [50, 0, 50, 0]) == pytest.approx(1 / 3)
    # The assignment of most total overlap: greedy would give track 7 (0.74, the best pair)
    # to person 1 and leave person 2 with track 8, under the threshold (0.18).
    c = np.array([40.0, 0.0, 140.0, 200.0])  # person 2, overlapping person 1
    tracks = {7: np.array([15.0, 0.0, 115.0, 200.0]), 8: np.array([-30.0, 0.0, 70.0, 200.0])}
    assert box_iou(A, tracks[7]) > box_iou(c, tracks[7]) > box_iou(A, tracks[8]) > 0.3
    assert box_iou(c, tracks[8]) < 0.3
    assert match_frame({1: A, 2: c}, tracks, 0.3) == {1: 8, 2: 7}
    assert match_frame({1: A}, {5: B}, 0.3) == {}


def test_clean_tracks_score_zero():
    r = score(_labels(5), {f: {0: A, 1: B} for f in range(5)})
    assert r.people[1].switches == r.people[2].switches == 0
    assert r.people[1].fragments == 0 and r.people[1].matched == 5
    assert r.jumps == {0: 0, 1: 0}


def test_swap_counts_switches_and_jumps():
    tracks = {f: ({0: A, 1: B} if f < 3 else {0: B, 1: A}) for f in range(6)}
    r = score(_labels(6), tracks)
    assert r.people[1].switches == 1 and r.people[2].switches == 1
    assert r.jumps == {0: 1, 1: 1}
    assert r.people[1].tracks == [0, 1]


def test_single_tracker_following_the_other_person():
    # One track, on person 1 then on person 2: person 1 is lost, the track jumps.
    tracks = {f: {0: (A if f < 3 else B)} for f in range(6)}
    r = score(_labels(6), tracks)
    assert r.jumps == {0: 1}
    assert r.people[1].matched == 3 and r.people[2].matched == 3
    assert r.people[2].switches == 0


def test_fragmentation():
    tracks = {0: {0: A}, 1: {}, 2: {}, 3: {4: A}, 4: {4: A}}
    r = score(Labels("x", (1,), {f: {1: A} for f in range(5)}), tracks)
    assert r.people[1].fragments == 1 and r.people[1].switches == 1
    assert r.people[1].matched == 3


def test_committed_labels_load(tmp_path):
    files = sorted(DATA.glob("*.json"))
    assert len(files) == 5
    for f in files:
        lab = load_labels(f)
        assert set(lab.main) == {1, 2}
        assert len(lab.boxes) >= 6
        assert all(p in (1, 2, 3) for frame in lab.boxes.values() for p in frame)
    bad = tmp_path / "bad.json"
    bad.write_text('{"kind": "something else"}')
    with pytest.raises(BadGroundTruth):
        load_labels(bad)


def test_tracks_that_are_no_labelled_person_are_listed_with_their_length():
    # Labels on frames 0, 10, 20, 40; track 0 is person 1 throughout, track 5 sits elsewhere on
    # frames 12-14 (between labelled frames: compared with frame 10's boxes), track 6 is
    # person 2 only between labelled frames, track 9 lives where no labelled frame is near.
    labels = Labels("x", (1, 2), {f: {1: A, 2: B} for f in (0, 10, 20, 40)})
    far = np.array([600.0, 0.0, 700.0, 200.0])
    tracks = {f: {0: A} for f in range(41)}
    for f in (12, 13, 14):
        tracks[f][5] = far
    tracks[16][6] = B
    tracks[30][9] = far
    # Track 7, on frames 2-3, on person 1's legs beside track 0: a part of someone tracked.
    for f in (2, 3):
        tracks[f][7] = np.array([0.0, 100.0, 100.0, 200.0])
    got = unlabelled_tracks(labels, tracks)
    assert [(u.track, u.frames, u.first) for u in got] == [(5, 3, 12), (7, 2, 2)]
    # Half the labelled frames' median spacing (10) is how near a labelled frame must be.
    assert [u.track for u in unlabelled_tracks(labels, tracks, near=10)] == [5, 7, 9]
    assert unlabelled_tracks(Labels("x", (), {}), tracks) == []
