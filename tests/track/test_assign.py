"""Association of people between frames: similarity, optimal pairing, duplicates."""

import numpy as np
import pytest

from monocap.detect.geometry import Roi
from monocap.track.assign import Body, TrackerSettings, associate, duplicates, keypoint_similarity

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
