"""Association of people between frames: similarity, optimal pairing, duplicates."""

import numpy as np
import pytest

from monocap.detect.geometry import Roi
from monocap.track.assign import (
    Body,
    TrackerSettings,
    associate,
    duplicates,
    keypoint_similarity,
    part_of,
)

S = TrackerSettings()
GRID = np.stack(np.meshgrid(np.arange(3.0), np.arange(6.0)), axis=-1).reshape(18, 2) * 40


def _body(x: float, y: float = 0.0, conf: float = 1.0) -> Body:
    xy = GRID + (x, y)
    return Body(Roi(x + 40, y + 100, 250, 250), xy, np.full(18, conf))


def test_keypoint_similarity():
    assert keypoint_similarity(_body(0), _body(0), S.oks_sigma) == pytest.approx(1.0)
    near, far = (keypoint_similarity(_body(0), _body(d), S.oks_sigma) for d in (10, 200))
    assert 0.5 < near < 1.0 and far < 1e-3
    assert keypoint_similarity(_body(0), _body(0, conf=0.0), S.oks_sigma) == 0.0


def test_associate_is_optimal_and_gated():
    tracks = [_body(0), _body(300)]
    # Each candidate pairs with the track it is near; the far one stays unpaired.
    cands = [_body(300 - 20), _body(5), _body(2000)]
    assert associate(tracks, cands, S) == {0: 1, 1: 0}
    assert associate([], cands, S) == {} and associate(tracks, [], S) == {}


def test_duplicates_keep_the_first():
    bodies = [_body(0), _body(8), _body(400), _body(0, conf=0.0)]
    assert duplicates(bodies, S) == [0, 2, 3]


def test_a_crop_of_someones_legs_is_a_part_of_them():
    person = _body(0)
    # The legs crop: the six lowest keypoints (rows 12-17 of the grid) where the person's
    # are, within a few pixels, its upper body guessed far off.
    xy = person.xy.copy()
    xy[:12] += (150.0, -80.0)
    xy[12:] += 3.0
    legs = Body(person.roi, xy, np.ones(18))
    assert part_of(legs, person, S)
    # Not when those points are unsure, nor when too few coincide, nor with 0 part_points.
    unsure = np.where(np.arange(18) >= 12, 0.3, 1.0)
    assert not part_of(Body(person.roi, xy, unsure), person, S)
    xy3 = person.xy + (150.0, -80.0)
    xy3[15:] = person.xy[15:]
    assert not part_of(Body(person.roi, xy3, np.ones(18)), person, S)
    assert not part_of(legs, person, TrackerSettings(part_points=0))
    # Someone beside, or behind at another size and a little aside, shares no such point
    # (a person centred right behind shares those about the centre: hidden anyway).
    assert not part_of(_body(100), person, S)
    behind = Body(person.roi, person.xy * 0.6 + (60.0, 20.0), np.ones(18))
    assert not part_of(behind, person, S)
