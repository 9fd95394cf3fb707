"""Cold-start initialisation of one frame from its 2D keypoints.

The body model stands upright facing the camera at zero pose, so only the facing (towards
or away from the camera, from the left/right order of the shoulders or hips in the image)
and the translation need a guess. Depth comes from the ratio of the rest model's spread to
the detected keypoints' spread in pixels; x and y from the keypoints' centroid.
"""

from __future__ import annotations

import numpy as np

from monocap.body.model import BodyParams
from monocap.errors import FrameError
from monocap.fit.measurements import Measurements
from monocap.fit.model import KeypointModel

# Body keypoints preferred for the depth guess (neck, shoulders, hips): stable at rest pose.
_TORSO = np.array([1, 2, 5, 8, 11])
_PAIRS = ((5, 2), (11, 8))  # (left, right) shoulders, hips


def facing_away(meas: Measurements) -> bool:
    """True when the subject's left side appears left of its right side in the image."""
    kp = meas.keypoints.get("body")
    if kp is None:
        return False
    ok = meas.confident("body")
    votes = [
        np.sign(kp.uv[left, 0] - kp.uv[right, 0])
        for left, right in _PAIRS
        if ok[left] and ok[right]
    ]
    return bool(votes) and float(np.sum(votes)) < 0


def initial_params(
    model: KeypointModel,
    meas: Measurements,
    intrinsics: tuple[float, float, float, float],
    phi: np.ndarray | None = None,
) -> BodyParams:
    """Zero pose (turned round if facing away), shape ``phi``, translation from the 2D."""
    fx, fy, cx, cy = intrinsics
    params = BodyParams.zeros(model.model)
    if phi is not None:
        params = params.replace(phi=np.asarray(phi, dtype=np.float64))
    root = model.model.joint_groups.get("root", (0,))[0]
    if facing_away(meas):
        theta = params.theta.copy()
        theta[root] = (0.0, np.pi, 0.0)
        params = params.replace(theta=theta)
    rest = model.keypoints(params)
    pts2d, pts3d = [], []
    for group in model.groups:
        if group not in meas.keypoints:
            continue
        ok = meas.confident(group)
        if group == "body" and np.count_nonzero(ok[_TORSO]) >= 3:
            mask = np.zeros_like(ok)
            mask[_TORSO] = ok[_TORSO]
            ok = mask
        rows = model.slices[group]
        pts2d.append(meas.keypoints[group].uv[ok])
        pts3d.append(rest[rows][ok])
        if group == "body" and len(pts2d[-1]) >= 2:
            break  # the body alone sets the scale when it is seen
    uv = np.concatenate(pts2d) if pts2d else np.zeros((0, 2))
    xyz = np.concatenate(pts3d) if pts3d else np.zeros((0, 3))
    if len(uv) < 2:
        raise FrameError("too few confident keypoints to place the body (need 2)")
    s_px = np.sqrt(np.mean(np.sum((uv - uv.mean(0)) ** 2, axis=1)))
    s_m = np.sqrt(np.mean(np.sum((xyz[:, :2] - xyz[:, :2].mean(0)) ** 2, axis=1)))
    if not s_px > 1e-6 or not s_m > 1e-9:
        raise FrameError("confident keypoints coincide; cannot place the body")
    f = 0.5 * (fx + fy)
    z = f * s_m / s_px - float(xyz[:, 2].mean())
    mean_uv = uv.mean(0)
    depth = z + float(xyz[:, 2].mean())
    tx = (mean_uv[0] - cx) * depth / fx - float(xyz[:, 0].mean())
    ty = (mean_uv[1] - cy) * depth / fy - float(xyz[:, 1].mean())
    return params.replace(t=np.array([tx, ty, z]))
