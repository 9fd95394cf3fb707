"""Several people: the detector's tiles, and when a detection is a tracked person again."""

from monocap.detect.geometry import Roi
from monocap.detect.multi import same_place, tile_squares


def test_tiles_cover_the_long_side_with_overlap():
    assert tile_squares(1088, 1920) == [(0, 0, 1088), (0, 416, 1088), (0, 832, 1088)]
    assert tile_squares(1920, 1080) == [(0, 0, 1080), (420, 0, 1080), (840, 0, 1080)]
    assert tile_squares(640, 600) == []  # near square: the whole frame is the tile
    for w, h in ((1768, 994), (500, 1400)):
        tiles = tile_squares(w, h)
        starts = [x + y for x, y, _ in tiles]
        side = tiles[0][2]
        assert starts[0] == 0 and starts[-1] + side == max(w, h)
        assert all(b - a <= 0.75 * side for a, b in zip(starts, starts[1:], strict=False))


def test_same_place_is_the_same_centre_and_size():
    man = Roi(500, 800, 900, 900)
    assert same_place(man, Roi(540, 780, 860, 860), 0.25)
    # Side by side, 400 px apart: the regions overlap by half, yet two people.
    assert not same_place(man, Roi(900, 790, 850, 850), 0.25)
    # Right behind, further away (a smaller region on the same centre): two people.
    assert not same_place(man, Roi(510, 790, 480, 480), 0.25)
