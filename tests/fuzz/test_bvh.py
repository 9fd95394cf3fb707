"""BVH motion files for ``monocap synth``: every kind of damage is exit 15, one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from monocap.errors import BadGroundTruth
from monocap.evaluate.bvh import parse_bvh

from .fuzzlib import assert_clean_failure, broken_bytes, invoke

GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site { OFFSET 0 -40 0 }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
1 90 0 0 5 0 10 0 0
"""

BROKEN = [
    ("no frames", GOOD.replace("Frames: 2", "Frames: 0")),
    ("negative frames", GOOD.replace("Frames: 2", "Frames: -3")),
    ("more frames than values", GOOD.replace("Frames: 2", "Frames: 5")),
    ("fewer frames than values", GOOD.replace("Frames: 2", "Frames: 1")),
    ("frames not a number", GOOD.replace("Frames: 2", "Frames: two")),
    ("zero frame time", GOOD.replace("0.0333333", "0")),
    ("negative frame time", GOOD.replace("0.0333333", "-1")),
    ("NaN frame time", GOOD.replace("0.0333333", "nan")),
    (
        "unknown channel",
        GOOD.replace(
            "Zrotation Xrotation Yrotation\n    End", "Qrotation Xrotation Yrotation\n    End"
        ),
    ),
    ("channel count", GOOD.replace("CHANNELS 3", "CHANNELS 9")),
    ("negative channel count", GOOD.replace("CHANNELS 3", "CHANNELS -2")),
    ("a value is text", GOOD.replace("1 90 0 0 5", "1 ninety 0 0 5")),
    ("a value is inf", GOOD.replace("1 90 0 0 5", "1 inf 0 0 5")),
    ("unbalanced braces", GOOD.replace("  }\n}", "  }\n")),
    ("no MOTION", GOOD.split("MOTION")[0]),
    ("no joints", "HIERARCHY\nMOTION\nFrames: 1\nFrame Time: 0.1\n"),
    ("offset missing values", GOOD.replace("OFFSET 10 0 0", "OFFSET 10")),
    (
        "channels outside a joint",
        GOOD.replace("End Site { OFFSET 0 -40 0 }", "End Site { CHANNELS 1 Xrotation }"),
    ),
]


@pytest.mark.parametrize("what, text", BROKEN, ids=[w for w, _ in BROKEN])
def test_parse(what: str, text: str):
    with pytest.raises(BadGroundTruth):
        parse_bvh(text)


def test_parse_bytes():
    parse_bvh(GOOD)
    for _what, data in broken_bytes(GOOD.encode()):
        with pytest.raises(BadGroundTruth):
            parse_bvh(data.decode("latin-1"))


def test_synth_with_broken_bvh(tmp_path: Path):
    path = tmp_path / "m.bvh"
    for what, data in [("binary", bytes(range(256)) * 4), ("no frames", BROKEN[0][1].encode())]:
        path.write_bytes(data)
        res = invoke(
            "synth", tmp_path / "out", "--motion", path, "--frames", "2", "--size", "64x64"
        )
        assert_clean_failure(res, 15, "BVH" if what == "binary" else "Frames"), what
        assert not (tmp_path / "out" / "gt.npz").exists()
    res = invoke("synth", tmp_path / "out", "--motion", tmp_path / "none.bvh", "--frames", "2")
    assert_clean_failure(res, 3)
    (tmp_path / "map.json").write_text("[1, 2]")
    path.write_text(GOOD)
    res = invoke("synth", tmp_path / "out", "--motion", path, "--joint-map", tmp_path / "map.json")
    assert_clean_failure(res, 2, "joint map")
