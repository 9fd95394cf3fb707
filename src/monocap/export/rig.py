"""The body model's skeleton and a sequence's motion, in the axes animation tools expect.

The model's rest frames are world-aligned (SMPL/Adam convention): every joint's rest
orientation is the identity, so its local rotation relative to its parent is simply
``R(theta_eff_j)`` and its rest offset is ``h_j - h_parent``. Exchange formats (glTF, BVH,
OBJ, PLY) are Y-up, right-handed, subject facing +Z; monocap's camera coordinates are
x right, y down, z forward with the subject facing the camera (-z). A half turn about x maps
one to the other: ``(x, y, z) -> (x, -y, -z)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from monocap.body import BodyModel, effective_pose, lbs, rest_joints

# Camera/model coordinates -> Y-up exchange coordinates (a proper rotation: det = +1).
Y_UP = np.diag([1.0, -1.0, -1.0])
# Camera/model coordinates -> Z-up (Blender's own axes, what its PLY importer assumes):
# x right, z up, subject facing -Y (Blender's front view looks along +Y at them).
Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# Characters three.js strips from node names (PropertyBinding.sanitizeNodeName), so a name
# with one of them no longer matches after loading: "wrist.L" becomes "wristL".
_RESERVED = "[].:/"


def export_name(name: str) -> str:
    """A joint name every exchange format keeps as it is: ``wrist.L`` -> ``wrist_L``.

    Dots and the other characters three.js removes become ``_``, spaces too (three.js
    turns them into ``_``). Blender reads ``_L`` / ``_R`` as left / right like ``.L``.
    """
    out = name.replace(" ", "_")
    for c in _RESERVED:
        out = out.replace(c, "_")
    return out


def export_names(names: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """:func:`export_name` of each; ValueError if two would become one."""
    out = tuple(export_name(n) for n in names)
    if len(set(out)) != len(out):
        raise ValueError("joint names collide once made safe for exchange formats")
    return out


def to_y_up(points: np.ndarray) -> np.ndarray:
    """Points ``(..., 3)`` metres from camera coordinates to the Y-up exchange axes."""
    return np.asarray(points, np.float64) * np.diag(Y_UP)


def to_z_up(points: np.ndarray) -> np.ndarray:
    """Points ``(..., 3)`` metres from camera coordinates to Z-up axes (subject facing -Y)."""
    return np.asarray(points, np.float64) @ Z_UP.T


def rotations_to_y_up(rot: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` conjugated into the Y-up axes: ``C R C^T``."""
    return Y_UP @ np.asarray(rot, np.float64) @ Y_UP.T


@dataclass(frozen=True)
class RigMotion:
    """A skeleton with constant bone offsets and per-frame local rotations, Y-up metres.

    ``names`` are the exchange names (:func:`export_name`: ``wrist_L`` for the model's
    ``wrist.L``); ``rest_heads`` (J, 3) rest joint heads; ``offsets`` (J, 3) head minus
    parent head (the root's is its rest head); ``rotations`` (F, J, 3, 3) local rotations
    relative to the parent; ``root_positions`` (F, 3) the posed root head; ``times`` (F,)
    seconds.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    rest_heads: np.ndarray
    offsets: np.ndarray
    rotations: np.ndarray
    root_positions: np.ndarray
    times: np.ndarray

    @property
    def children(self) -> list[list[int]]:
        kids: list[list[int]] = [[] for _ in self.names]
        for j, p in enumerate(self.parents):
            if p >= 0:
                kids[int(p)].append(j)
        return kids

    def global_positions(self) -> np.ndarray:
        """Posed joint heads ``(F, J, 3)`` metres, Y-up, by forward kinematics."""
        return self.global_transforms()[1]

    def global_transforms(self, frames: slice | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations ``(F, J, 3, 3)`` and posed heads ``(F, J, 3)`` metres, Y-up, of
        all frames or of the ``frames`` slice."""
        part = slice(None) if frames is None else frames
        rotations, root = self.rotations[part], self.root_positions[part]
        n_f, n_j = rotations.shape[:2]
        pos = np.empty((n_f, n_j, 3))
        glob = np.empty_like(rotations)
        for j in range(n_j):
            p = int(self.parents[j])
            if p < 0:
                glob[:, j] = rotations[:, j]
                pos[:, j] = root
            else:
                glob[:, j] = glob[:, p] @ rotations[:, j]
                pos[:, j] = pos[:, p] + np.einsum("fab,b->fa", glob[:, p], self.offsets[j])
        return glob, pos


def samples_between(motion: RigMotion, keys: slice, per_key: int) -> RigMotion:
    """The motion a glTF player shows at ``per_key`` evenly spaced times from each key of
    ``keys`` to the next (the key itself first; the last key of the motion alone): local
    rotations slerped (the short way, as players do), root positions and times lerped.
    Of the keys' motion (``per_key`` 1) the slice itself."""
    n_f = motion.rotations.shape[0]
    idx = np.arange(n_f)[keys]
    nxt = np.minimum(idx + 1, n_f - 1)
    a, b = motion.rotations[idx], motion.rotations[nxt]
    rel = np.swapaxes(a, -1, -2) @ b  # (n, J, 3, 3)
    rotvec = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(*rel.shape[:2], 3)
    keep = np.ones((len(idx), per_key), bool)
    keep[idx == n_f - 1, 1:] = False  # past the last key there is nothing to play
    rots, roots, times = [], [], []
    for i in range(per_key):
        u = i / per_key
        turn = Rotation.from_rotvec((u * rotvec).reshape(-1, 3)).as_matrix()
        rots.append(a @ turn.reshape(rel.shape))
        roots.append((1 - u) * motion.root_positions[idx] + u * motion.root_positions[nxt])
        times.append((1 - u) * motion.times[idx] + u * motion.times[nxt])
    flat = keep.ravel()
    return RigMotion(
        names=motion.names,
        parents=motion.parents,
        rest_heads=motion.rest_heads,
        offsets=motion.offsets,
        rotations=np.stack(rots, axis=1).reshape(-1, *a.shape[1:])[flat],
        root_positions=np.stack(roots, axis=1).reshape(-1, 3)[flat],
        times=np.stack(times, axis=1).reshape(-1)[flat],
    )


def sample_times(times: np.ndarray, per_key: int) -> np.ndarray:
    """The times (seconds) of :func:`samples_between` over all keys at ``times`` (F,)."""
    times = np.asarray(times, np.float64)
    if len(times) < 2 or per_key == 1:
        return times
    u = np.arange(per_key) / per_key
    inner = (1 - u) * times[:-1, None] + u * times[1:, None]
    return np.append(inner.ravel(), times[-1])


def rest_skeleton(model: BodyModel, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rest heads (J, 3) and offsets (J, 3) in Y-up metres for shape phi (S,)."""
    heads = to_y_up(rest_joints(model, phi))
    offsets = heads.copy()
    child = model.parents >= 0
    offsets[child] = heads[child] - heads[model.parents[child]]
    return heads, offsets


def rig_motion(
    model: BodyModel, theta: np.ndarray, t: np.ndarray, phi: np.ndarray, times: np.ndarray
) -> RigMotion:
    """The motion of ``theta`` (F, J, 3) radians and ``t`` (F, 3) metres with shape phi (S,).

    Rotations include the model's joint coupling (twist bones, toes), so forward kinematics
    of the result reproduce :func:`monocap.body.posed_joints` exactly.
    """
    theta = np.asarray(theta, np.float64)
    n_f, n_j = theta.shape[:2]
    eff = np.stack([effective_pose(model, th) for th in theta]) if n_f else theta
    rot = lbs.rodrigues(eff.reshape(-1, 3)).reshape(n_f, n_j, 3, 3)
    heads, offsets = rest_skeleton(model, phi)
    root = int(np.flatnonzero(model.parents < 0)[0])
    return RigMotion(
        names=export_names(model.joint_names),
        parents=np.asarray(model.parents, np.int64),
        rest_heads=heads,
        offsets=offsets,
        rotations=rotations_to_y_up(rot),
        root_positions=heads[root] + to_y_up(np.asarray(t, np.float64)),
        times=np.asarray(times, np.float64),
    )


def fill_gaps(motion: RigMotion, frames: np.ndarray, fps: float) -> tuple[RigMotion, np.ndarray]:
    """Resample to every frame from the first to the last present one (BVH needs a fixed rate).

    Missing frames get slerped rotations and linearly interpolated root positions between
    their neighbours. Returns the filled motion and the (F',) source indices it covers.
    """
    frames = np.asarray(frames, np.int64)
    full = np.arange(frames[0], frames[-1] + 1, dtype=np.int64)
    if len(full) == len(frames):
        return motion, frames
    n_j = motion.rotations.shape[1]
    rots = np.empty((len(full), n_j, 3, 3))
    for j in range(n_j):
        key = Rotation.from_matrix(motion.rotations[:, j])
        if len(frames) == 1:
            rots[:, j] = key.as_matrix()[0]
        else:
            rots[:, j] = Slerp(frames.astype(float), key)(full.astype(float)).as_matrix()
    pos = np.stack([np.interp(full, frames, motion.root_positions[:, a]) for a in range(3)], 1)
    step = 1.0 / fps
    return RigMotion(
        names=motion.names,
        parents=motion.parents,
        rest_heads=motion.rest_heads,
        offsets=motion.offsets,
        rotations=rots,
        root_positions=pos,
        times=(full - full[0]) * step,
    ), full


def quaternions_xyzw(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(F, 4)`` x, y, z, w of ``rot`` (F, 3, 3), signs kept continuous.

    Consecutive quaternions are flipped to a positive dot product, so that players
    interpolating linearly between keys take the short way round.
    """
    q = Rotation.from_matrix(rot).as_quat()
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


def quaternions_xyzw_many(rot: np.ndarray) -> np.ndarray:
    """:func:`quaternions_xyzw` of ``rot`` (F, N, 3, 3) along F for each of N: (F, N, 4)."""
    n_f, n = rot.shape[:2]
    if not n_f or not n:
        return np.zeros((n_f, n, 4))
    q = matrix_quaternions(rot.reshape(-1, 3, 3)).reshape(n_f, n, 4)
    # Flip each key to a positive dot product with the (flipped) one before it.
    step = np.sign(np.einsum("fnc,fnc->fn", q[1:], q[:-1]))
    step[step == 0] = 1.0
    flip = np.concatenate([np.ones((1, n)), np.cumprod(step, axis=0)])
    return q * flip[..., None]


def matrix_quaternions(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) x, y, z, w of rotation matrices ``m`` (N, 3, 3), by the
    largest of the four diagonal combinations (Shepperd's method: well conditioned for
    every rotation), in numpy for the many helper keys."""
    m = np.asarray(m, np.float64)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    cand = np.stack([m00 + m11 + m22, m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11], 1)
    pick = np.argmax(cand, axis=1)
    r = 0.5 * np.sqrt(np.maximum(1.0 + cand[np.arange(len(m)), pick], 1e-300))  # >= 0.5
    inv = 0.25 / r
    a = m[:, 2, 1] - m[:, 1, 2]
    b = m[:, 0, 2] - m[:, 2, 0]
    c = m[:, 1, 0] - m[:, 0, 1]
    xy, xz, yz = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    q = np.empty((len(m), 4))
    by = [
        (r, a * inv, b * inv, c * inv),  # w largest: (w, x, y, z)
        (a * inv, r, xy * inv, xz * inv),
        (b * inv, xy * inv, r, yz * inv),
        (c * inv, xz * inv, yz * inv, r),
    ]
    for k, (w, x, y, z) in enumerate(by):
        sel = pick == k
        q[sel] = np.stack([x[sel], y[sel], z[sel], w[sel]], 1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)
