"""Upper-body-only video: the paper's "torso and legs point vertically downward".

When a frame shows no knee and no ankle (none confident inside the image), whatever the
detector guessed for the legs is replaced: the knees', ankles' and feet's 2D keypoints are
dropped, and the parts hip -> knee and knee -> ankle get the POF target "straight down"
(camera +y, OpenCV's down), as do neck -> hip for a hip that is not seen either. Their
confidence is ``Weights.vertical_assumption``.
"""

from __future__ import annotations

import numpy as np

from monocap.fit.measurements import (
    BOX_MIN_CONF,
    PART_GROUPS,
    Keypoints2D,
    Measurements,
    Orientations,
    inside_image,
)

VERTICAL_DOWN = np.array([0.0, 1.0, 0.0])
HIPS = (8, 11)
LEG_KEYPOINTS = (9, 10, 12, 13)  # knees, ankles
THIGH_SHIN_PARTS = (7, 8, 10, 11)  # hip -> knee, knee -> ankle (skeleton.BODY_PARTS)
HIP_PARTS = {8: 6, 11: 9}  # hip keypoint -> its part neck -> hip


def seen(meas: Measurements, group: str, image_size: tuple[int, int] | None) -> np.ndarray:
    """(K,) bool: confident keypoints, inside the image when its (W, H) is given."""
    ok = meas.confident(group, BOX_MIN_CONF)
    if image_size is not None and group in meas.keypoints:
        ok &= inside_image(meas.keypoints[group].uv, image_size)
    return ok


def is_upper_body_only(meas: Measurements, image_size: tuple[int, int] | None = None) -> bool:
    """True when the body is detected but no knee or ankle is seen."""
    if "body" not in meas.keypoints or not np.any(meas.confident("body")):
        return False
    return not np.any(seen(meas, "body", image_size)[list(LEG_KEYPOINTS)])


def assume_vertical_legs(
    meas: Measurements, weight: float, image_size: tuple[int, int] | None = None
) -> Measurements:
    """``meas`` with the legs replaced by the vertical assumption (module docstring)."""
    kps = dict(meas.keypoints)
    body_seen = seen(meas, "body", image_size)
    if "body" in kps:
        conf = kps["body"].conf.copy()
        conf[list(LEG_KEYPOINTS)] = 0.0
        for hip in HIPS:
            if not body_seen[hip]:
                conf[hip] = 0.0
        kps["body"] = Keypoints2D(kps["body"].uv, conf)
    for foot in ("L_foot", "R_foot"):
        if foot in kps:
            kps[foot] = Keypoints2D(kps[foot].uv, np.zeros_like(kps[foot].conf))
    n_parts = len(PART_GROUPS["body"])
    po = meas.pofs.get("body")
    dirs = np.zeros((n_parts, 3)) if po is None else np.array(po.dirs, dtype=np.float64)
    conf = np.zeros(n_parts) if po is None else np.array(po.conf, dtype=np.float64)
    down = list(THIGH_SHIN_PARTS) + [p for hip, p in HIP_PARTS.items() if not body_seen[hip]]
    dirs[down] = VERTICAL_DOWN
    conf[down] = weight
    return Measurements(kps, {**meas.pofs, "body": Orientations(dirs, conf)})
