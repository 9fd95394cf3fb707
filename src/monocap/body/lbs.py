"""Pure numpy linear-blend-skinning math, in the style of smplx's ``lbs.py``.

Conventions (see docs/body_model.md): ``theta`` is one axis-angle vector per joint, in the
world-aligned axes of the rest pose (as in SMPL and Adam), so joint ``j`` rotates its subtree
about its posed head by ``G_parent @ R(theta_j) @ G_parent.T``. ``G`` (J, 3, 3) are the
global skinning rotations and ``w`` (J, 3) the posed joint heads; a point ``x`` of the rest
mesh bound to joint ``j`` moves to ``G_j @ (x - h_j) + w_j``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

_EPS = 1e-8


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices: ``(N, 3) -> (N, 3, 3)`` with ``skew(a) @ b == a x b``."""
    v = np.asarray(v, dtype=np.float64)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _angle_terms(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Angle, sin(a)/a, (1-cos a)/a^2 and (a - sin a)/a^3, with series near zero."""
    a2 = np.einsum("...i,...i->...", theta, theta)
    a = np.sqrt(a2)
    small = a < 1e-4
    safe = np.where(small, 1.0, a)
    s = np.where(small, 1.0 - a2 / 6.0, np.sin(safe) / safe)
    c = np.where(small, 0.5 - a2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    d = np.where(small, 1.0 / 6.0 - a2 / 120.0, (safe - np.sin(safe)) / safe**3)
    return a, s, c, d


_OFF_DIAG = np.array([1, 2, 3, 5, 6, 7])
_SKEW_COMPONENT = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


def _with_skew(theta: np.ndarray, diag: np.ndarray, k: np.ndarray, o: np.ndarray) -> np.ndarray:
    """``diag * I + k * skew(theta) + o * theta theta^T`` for (N, 3) theta and (N,) scalars."""
    out = o[..., None, None] * theta[..., :, None] * theta[..., None, :]
    flat = out.reshape(out.shape[:-2] + (9,))  # a view: out is new
    flat[..., ::4] += diag[..., None]
    # The skew part in two whole-array steps: + k theta_c * sign at (0,1) (0,2) (1,0) (1,2)
    # (2,0) (2,1) (subtracting is adding the negated value, so each entry comes out the same
    # as entry by entry).
    kt = k[..., None] * theta
    flat[..., _OFF_DIAG] += kt[..., _SKEW_COMPONENT] * _SKEW_SIGN
    return out


def rodrigues(theta: np.ndarray) -> np.ndarray:
    """Rotation matrices of axis-angle vectors: ``(N, 3) radians -> (N, 3, 3)``."""
    theta = np.asarray(theta, dtype=np.float64)
    a, s, c, _ = _angle_terms(theta)
    # I + s K + c K^2 with K^2 = theta theta^T - a^2 I.
    return _with_skew(theta, 1.0 - c * a * a, s, c)


def left_jacobian(theta: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobians ``(N, 3) -> (N, 3, 3)``: ``dR(theta) = skew(Jl @ dtheta) @ R``."""
    theta = np.asarray(theta, dtype=np.float64)
    a, _, c, d = _angle_terms(theta)
    return _with_skew(theta, 1.0 - d * a * a, c, d)


# Where each entry of a flattened 3x3 ``diag I + k skew(theta)`` comes from in
# ``[diag, k theta, -k theta]`` (N, 7): the diagonal, then (0,1) = -k theta_z, (0,2) = k theta_y,
# (1,0) = k theta_z, (1,2) = -k theta_x, (2,0) = -k theta_y, (2,1) = k theta_x.
_SKEW_SOURCE = np.array([0, 6, 2, 3, 0, 4, 5, 1, 0])


def rotations_and_left_jacobians(
    theta: np.ndarray, rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rodrigues` of ``theta`` (N, 3) and :func:`left_jacobian` of ``theta[rows]``
    ((N, 3, 3) and (R, 3, 3)), the same values in fewer array operations: the angle terms
    once for both (sin once), both sets of matrices built in one go."""
    theta = np.asarray(theta, dtype=np.float64)
    # _angle_terms' arithmetic, entry by entry.
    a2 = np.einsum("...i,...i->...", theta, theta)
    a = np.sqrt(a2)
    small = a < 1e-4
    safe = np.where(small, 1.0, a)
    sin = np.sin(safe)
    s = np.where(small, 1.0 - a2 / 6.0, sin / safe)
    c = np.where(small, 0.5 - a2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    d = np.where(small, 1.0 / 6.0 - a2 / 120.0, (safe - sin) / safe**3)
    ar, cr, dr = a[rows], c[rows], d[rows]
    n = len(theta)
    # _with_skew of [theta, theta[rows]] with rodrigues' then left_jacobian's scalars;
    # subtracting k theta is adding its negation, so each entry comes out the same.
    th = np.concatenate([theta, theta[rows]])
    diag = np.concatenate([1.0 - c * a * a, 1.0 - dr * ar * ar])
    k = np.concatenate([s, cr])
    out = np.concatenate([c, dr])[:, None, None] * th[:, :, None] * th[:, None, :]
    kt = k[:, None] * th
    src = np.concatenate([diag[:, None], kt, -kt], axis=1)
    out = (out.reshape(-1, 9) + src[:, _SKEW_SOURCE]).reshape(-1, 3, 3)
    return out[:n], out[n:]


def rotation_log(rot: np.ndarray) -> np.ndarray:
    """Axis-angle vectors of rotation matrices ``(N, 3, 3) -> (N, 3)``, angle in [0, pi]."""
    rot = np.asarray(rot, dtype=np.float64)
    cos = np.clip((np.trace(rot, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack(
        [
            rot[..., 2, 1] - rot[..., 1, 2],
            rot[..., 0, 2] - rot[..., 2, 0],
            rot[..., 1, 0] - rot[..., 0, 1],
        ],
        axis=-1,
    )
    sin = np.sin(angle)
    out = np.where(
        (sin > 1e-6)[..., None],
        vee * (angle / (2.0 * np.where(sin > 1e-6, sin, 1.0)))[..., None],
        0.5 * vee,
    )
    # Near pi the antisymmetric part vanishes: take the axis from the symmetric part instead.
    near_pi = angle > np.pi - 1e-3
    if np.any(near_pi):
        sym = (rot[near_pi] + np.swapaxes(rot[near_pi], -1, -2)) / 2.0 - np.eye(3) * cos[near_pi][
            ..., None, None
        ]
        col = np.argmax(np.linalg.norm(sym, axis=-2), axis=-1)
        axis = sym[np.arange(len(col)), :, col]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.sign(np.einsum("ni,ni->n", axis, vee[near_pi]))
        sign[sign == 0] = 1.0
        out[near_pi] = axis * (angle[near_pi] * sign)[:, None]
    return out


def blend_shapes(template: np.ndarray, basis: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """Template plus a linear basis: ``(N, 3) + (N, 3, C) @ (C,) -> (N, 3)``."""
    coeffs = np.asarray(coeffs, dtype=np.float64)
    if basis.shape[-1] == 0 or not np.any(coeffs):
        return np.array(template, dtype=np.float64)
    return template + basis @ coeffs


def kinematic_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Joints grouped by depth (root first), so each level's parents lie in earlier levels."""
    parents = np.asarray(parents, dtype=np.int64)
    depth = np.zeros(len(parents), dtype=np.int64)
    for j in range(len(parents)):
        if parents[j] >= j and parents[j] >= 0:
            raise ValueError("joints must be ordered parents first")
        depth[j] = 0 if parents[j] < 0 else depth[parents[j]] + 1
    return [np.flatnonzero(depth == d) for d in range(depth.max() + 1)]


def doubling_rounds(parents: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The pointer-doubling schedule of :func:`forward_kinematics` for ``parents`` (J,):
    per round, the joints ``idx`` still composing and the ancestor ``up`` each takes its
    frame from (both (n_r,) int64); it depends on the tree alone, so callers that pose one
    tree many times compute it once."""
    anc = np.asarray(parents, dtype=np.int64).copy()
    idx = np.flatnonzero(anc >= 0)
    rounds = []
    while len(idx):
        up = anc[idx]
        rounds.append((idx, up))
        anc[idx] = anc[up]
        idx = idx[anc[idx] >= 0]
    return tuple(rounds)


def forward_kinematics(
    rot_local: np.ndarray,
    transl: np.ndarray,
    heads: np.ndarray,
    parents: np.ndarray,
    rounds: tuple[tuple[np.ndarray, np.ndarray], ...] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations and posed heads down the tree.

    rot_local: (J, 3, 3) per-joint rotations ``R(theta_j)``; transl: (3,) metres, added to the
    root's head; heads: (J, 3) rest joint heads, metres; parents: (J,) int, -1 for roots;
    rounds: :func:`doubling_rounds` of ``parents`` when the caller keeps it.
    Returns ``G`` (J, 3, 3) with ``G_j = G_parent @ R_j`` and ``w`` (J, 3) with
    ``w_j = w_parent + G_parent (h_j - h_parent)``.
    """
    n = len(parents)
    is_root = parents < 0
    # Each joint's frame relative to its parent's, composed by pointer doubling: after
    # round r, A_j maps from 2^r generations up, so a depth-17 tree takes 5 rounds.
    A = np.zeros((n, 4, 4))
    A[:, :3, :3] = rot_local
    A[:, :3, 3] = np.where(is_root[:, None], heads + transl, heads - heads[parents])
    A[:, 3, 3] = 1.0
    for idx, up in doubling_rounds(parents) if rounds is None else rounds:
        A[idx] = A[up] @ A[idx]
    return A[:, :3, :3], A[:, :3, 3]


def skinning_weights_matrix(index: np.ndarray, weight: np.ndarray, n_joints: int) -> sp.csr_matrix:
    """Sparse ``(V, J)`` weights from per-vertex ``(V, k)`` joint indices and weights."""
    n_v, k = index.shape
    rows = np.repeat(np.arange(n_v), k)
    mat = sp.csr_matrix(
        (weight.reshape(-1).astype(np.float64), (rows, index.reshape(-1))), shape=(n_v, n_joints)
    )
    mat.eliminate_zeros()
    return mat


def skin(
    rest: np.ndarray, weights: sp.csr_matrix, G: np.ndarray, w: np.ndarray, heads: np.ndarray
) -> np.ndarray:
    """Linear blend skinning: ``(V, 3)`` rest points to posed points.

    weights: (V, J) sparse; G: (J, 3, 3), w: (J, 3) posed heads, heads: (J, 3) rest heads.
    Each point moves by the weight-blended affine map ``x -> G_j x + (w_j - G_j h_j)``.
    """
    offsets = w - np.einsum("jab,jb->ja", G, heads)
    affine = np.concatenate([G.reshape(-1, 9), offsets], axis=1)  # (J, 12)
    blended = weights @ affine  # (V, 12)
    rot = blended[:, :9].reshape(-1, 3, 3)
    return np.einsum("vab,vb->va", rot, rest) + blended[:, 9:]


def subtree_matrix(parents: np.ndarray) -> np.ndarray:
    """``(J, J)`` bool: ``[i, j]`` is true when ``j`` is ``i`` or one of its descendants."""
    parents = np.asarray(parents, dtype=np.int64)
    n = len(parents)
    out = np.eye(n, dtype=bool)
    for j in range(n):
        p = parents[j]
        while p >= 0:
            out[p, j] = True
            p = parents[p]
    return out
