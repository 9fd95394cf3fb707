"""A retargeted clip as a ``monocap synth`` motion, for a body of another shape.

The clip is resampled to the sequence's frame rate (nearest stored frame), turned so that
its first frame faces the camera's way (the view then turns it as for any motion), and its
root path is scaled by the ratio of the two bodies' leg lengths, so that a shorter person
takes shorter steps and the feet stay near the floor. Heights are measured from standing:
a zero vertical offset is the root of the rest body with its soles on the floor; the
horizontal path is centred on its range, so a walk crosses the view rather than leaving it.
"""

from __future__ import annotations

import numpy as np

from monocap.body import BodyModel, lbs, rest_joints, rest_vertices
from monocap.errors import UsageError
from monocap.evaluate.motion import Motion
from monocap.mocap.clipfile import RetargetedClip


def _leg_length(model: BodyModel, phi: np.ndarray) -> float:
    """Root head to left ankle at rest, metres."""
    heads = rest_joints(model, phi)
    return float(np.linalg.norm(heads[model.joint("foot.L")] - heads[0]))


def _standing_offset(model: BodyModel, phi: np.ndarray) -> float:
    """``t_y`` of the rest body standing on the floor (y = 0, y down): ``-max vertex y``."""
    return -float(rest_vertices(model, phi)[:, 1].max())


def heading_rotation(root_rot: np.ndarray) -> np.ndarray:
    """The turn ``(3, 3)`` about the model's vertical (y) axis that carries the rest facing
    direction (-z) onto the facing of ``root_rot (3, 3)``, seen from above."""
    f = root_rot @ np.array([0.0, 0.0, -1.0])
    a = np.arctan2(-f[0], -f[2])
    return lbs.rodrigues(np.array([[0.0, a, 0.0]]))[0]


def retargeted_motion(
    model: BodyModel, rc: RetargetedClip, phi: np.ndarray, n_frames: int, fps: float
) -> Motion:
    """``n_frames`` of ``rc`` at ``fps`` for a body of shape ``phi (S,)`` (module docstring)."""
    if rc.theta.shape[1] != model.n_joints:
        raise UsageError(
            f"the clip {rc.name} has {rc.theta.shape[1]} joints, the body model "
            f"{model.name!r} {model.n_joints}"
        )
    pick = np.rint(np.arange(n_frames) / fps * rc.fps).astype(np.int64)
    if pick[-1] >= rc.n_frames:
        raise UsageError(
            f"the clip {rc.name} lasts {rc.n_frames / rc.fps:.1f} s; --frames {n_frames} at "
            f"--fps {fps:g} needs {(n_frames - 1) / fps:.1f} s"
        )
    theta = np.array(rc.theta[pick], dtype=np.float64)
    trans = np.array(rc.trans[pick], dtype=np.float64)
    turn = heading_rotation(lbs.rodrigues(theta[:1, 0])[0])
    theta[:, 0] = lbs.rotation_log(turn.T @ lbs.rodrigues(theta[:, 0]))
    scale = _leg_length(model, phi) / _leg_length(model, rc.phi)
    offset = (trans - trans[0]) @ turn  # rows: turn.T @ (t - t0)
    offset *= scale
    offset[:, 1] = (trans[:, 1] - _standing_offset(model, rc.phi)) * scale
    for axis in (0, 2):
        offset[:, axis] -= 0.5 * (offset[:, axis].min() + offset[:, axis].max())
    sigma = np.zeros((n_frames, model.n_expr))
    return Motion(f"cmu:{rc.name}", theta, np.zeros(n_frames), offset, sigma)
