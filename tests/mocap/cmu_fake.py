"""A CMU-like clip made here: the CMU skeleton's rest pose (data README) moved by known
bone rotations through the README's forward kinematics, so tests need no CMU data."""

from __future__ import annotations

import numpy as np

from monocap.body import lbs
from monocap.mocap.cmu import CMU_JOINTS, CMU_PARENTS, CmuClip

# The bind pose of the CMU files (metres, Y up, facing +Z, hip at the origin).
REST = np.array(
    [
        [0.0, 0.0, 0.0], [0.0, 0.207, -0.007], [0.0, 0.324, -0.012], [0.0, 0.546, -0.034],
        [-0.002, 0.617, -0.022], [0.027, 0.517, -0.061], [0.115, 0.497, -0.046],
        [0.396, 0.48, -0.041], [0.622, 0.488, 0.029], [-0.027, 0.517, -0.061],
        [-0.115, 0.497, -0.046], [-0.396, 0.48, -0.041], [-0.622, 0.488, 0.029],
        [0.088, 0.044, 0.012], [0.088, 0.026, -0.01], [0.088, -0.342, -0.002],
        [0.08, -0.793, -0.054], [-0.088, 0.044, 0.012], [-0.088, 0.026, -0.01],
        [-0.088, -0.342, -0.002], [-0.08, -0.793, -0.054],
    ]
)  # fmt: skip
LIMB = np.array(
    [0.098, 0.117, 0.206, 0.072, 0.114, 0.091, 0.282, 0.237, 0.074, 0.091, 0.282, 0.237,
     0.074, 0.028, 0.368, 0.454, 0.127, 0.028, 0.368, 0.454, 0.127]
)  # fmt: skip
# Tip directions of the end joints (head up, hands along the arm, feet forward and down).
TIP = {4: (0, 1, 0.1), 8: (1, 0, 0.2), 12: (-1, 0, 0.2), 16: (0, -0.5, 1), 20: (0, -0.5, 1)}


def _align_x(d: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) whose +X column points along ``d``."""
    x = d / np.linalg.norm(d)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def _quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) w, x, y, z of rotations (..., 3, 3)."""
    v = lbs.rotation_log(rot.reshape(-1, 3, 3))
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    axis = np.where(a > 1e-12, v / np.maximum(a, 1e-12), 0.0)
    q = np.concatenate([np.cos(a / 2), axis * np.sin(a / 2)], axis=-1)
    return q.reshape(rot.shape[:-2] + (4,))


def rest_rotations() -> np.ndarray:
    children = {p: j for j, p in reversed(list(enumerate(CMU_PARENTS))) if p >= 0}
    children.update({0: 1, 2: 3})  # hip -> abdomen, chest -> neck (as in the files)
    out = []
    for j in range(len(CMU_JOINTS)):
        d = np.asarray(TIP[j], float) if j in TIP else REST[children[j]] - REST[j]
        out.append(_align_x(d))
    return np.asarray(out)


def fake_clip(bend: np.ndarray, root: np.ndarray, yaw: np.ndarray, name: str = "99_01") -> CmuClip:
    """A clip from per-frame bone rotations ``bend (F, 21, 3)`` axis-angle (each relative to its
    parent, world axes), root positions ``root (F, 3)`` and headings ``yaw (F,)`` radians."""
    n, j = bend.shape[:2]
    rest_rot = rest_rotations()
    q_bone = np.zeros((n, j, 3, 3))
    pos = np.zeros((n, j, 3))
    turn = lbs.rodrigues(np.stack([np.zeros(n), yaw, np.zeros(n)], axis=1))
    for i in range(j):
        p = CMU_PARENTS[i]
        local = lbs.rodrigues(bend[:, i])
        if p < 0:
            q_bone[:, i] = turn @ local
            pos[:, i] = root
        else:
            q_bone[:, i] = q_bone[:, p] @ local
            pos[:, i] = pos[:, p] + q_bone[:, p] @ (REST[i] - REST[p])
    rot = q_bone @ rest_rot
    return CmuClip(
        name=name,
        subject=name.split("_")[0].zfill(3),
        positions=pos,
        rotations=_quat(rot),
        rest_positions=REST.copy(),
        rest_rotations=_quat(rest_rot),
        limb_lengths=LIMB.copy(),
        fps=24.0,
    )


def walking_clip(n: int = 12) -> CmuClip:
    """A few frames of swinging legs and arms, bent knees and elbows, travelling forward."""
    t = np.arange(n) / 24.0
    bend = np.zeros((n, len(CMU_JOINTS), 3))
    swing = 0.4 * np.sin(2 * np.pi * t)
    for thigh, sign in ((14, 1), (18, -1)):
        bend[:, thigh, 0] = sign * swing
        bend[:, thigh + 1, 0] = 0.3 + 0.2 * np.cos(2 * np.pi * t)  # knee flexion
    for shoulder, sign in ((6, 1), (10, -1)):
        bend[:, shoulder, 2] = -sign * 1.1  # arms down from the T-pose
        bend[:, shoulder + 1, 1] = -sign * 0.6  # elbows bent forward
    bend[:, 1, 0] = 0.05
    root = np.stack([np.zeros(n), 0.9 + 0.01 * np.cos(4 * np.pi * t), 1.2 * t], axis=1)
    return fake_clip(bend, root, np.full(n, 0.3))
