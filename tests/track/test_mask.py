"""monocap.track.mask: other people's capsules painted over, the searched person's kept."""

from __future__ import annotations

import numpy as np

from monocap.skeleton import BODY_KEYPOINTS
from monocap.track.mask import MASK_RADIUS, body_mask, mask_others


def _person(x: float) -> dict[str, np.ndarray]:
    """A standing person 300 px tall centred on column ``x``: 18 body keypoints."""
    xy = np.zeros((len(BODY_KEYPOINTS), 2))
    rows = {
        "nose": -140,
        "neck": -110,
        "shoulder": -100,
        "elbow": -50,
        "wrist": 0,
        "hip": 0,
        "knee": 80,
        "ankle": 160,
        "eye": -145,
        "ear": -140,
    }
    for k, name in enumerate(BODY_KEYPOINTS):
        kind = next(r for r in rows if r in name)
        side = -1 if name.startswith("R_") else (1 if name.startswith("L_") else 0)
        width = 40 if kind in ("shoulder", "elbow", "wrist") else 15
        xy[k] = (x + side * width, 200 + rows[kind])
    return {"body_xy": xy, "body_conf": np.ones(len(xy))}


def test_body_mask_covers_the_limbs_and_not_beside_them() -> None:
    p = _person(200)
    m = body_mask(p, (400, 500), MASK_RADIUS)
    size = 300  # the person's keypoint box: 300 px tall
    assert m[200, 200] and m[280, 185] and m[150, 240]  # hips, knee, elbow
    assert not m[200, 200 + 40 + int(MASK_RADIUS * size) + 5]  # beside the wrist
    assert not m[:, 320:].any()


def test_mask_others_paints_others_and_keeps_own() -> None:
    img = np.full((400, 500, 3), 200, np.uint8)
    img[:, 250:] = 0
    me, other = _person(200), _person(260)
    before = img.copy()
    out = mask_others(img, [other], me)
    assert out is not img and (img == before).all()  # the input unchanged
    fill = img.reshape(-1, 3).mean(axis=0).round()
    assert (out[200, 275] == fill).all()  # the other's right hip side, off my body
    assert (out[200, 200] == img[200, 200]).all()  # my hips, inside the other's capsules too
    assert mask_others(img, [], me) is img
