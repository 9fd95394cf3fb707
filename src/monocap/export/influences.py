"""Skinning with fewer influences per vertex: the weights fitted to reproduce the full skinning.

Engines that read only four bone influences per vertex (three.js, Unity's default quality)
would otherwise take the four strongest and renormalise them, which moves shoulder vertices
by centimetres: the dropped weights belong to joints (clavicle, twist bones, spine) that do
not move like the kept ones. Instead, per vertex, :func:`fit_influences` picks the ``n``
joints and non-negative weights (summing to one) that minimise the squared distance to the
fully skinned vertex over a fixed set of poses (:func:`training_poses`), exactly: every
support of at most ``n`` of the vertex's own joints is tried, each with its equality-
constrained least-squares weights, and the best one with no negative weight is kept. That is
the optimum of the non-negative problem, since the optimum's support is one of those tried.

The vertex under joint ``j`` in pose ``p`` is the affine image ``a_pj = G_pj (v - h_j) + x_pj``
(``G`` the joint's global rotation, ``h`` its rest head, ``x`` its posed head); with weights
``w`` summing to one the error is ``sum_j w_j (a_pj - b_p)``, ``b_p`` the full skinning, so
the objective is ``w^T M w`` with the Gram matrix ``M`` of those differences over all poses.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from monocap.body import BodyModel, effective_pose, lbs, rest_joints, rest_vertices

# Poses the weights are fitted on, and a disjoint set they are checked on (docs, tests).
FIT_SEED, CHECK_SEED = 0, 1
N_POSES = 96
# Standard deviation per axis of the random joint rotations, radians: large body motions
# (a normal of 0.6 rad per axis reaches past 90 degrees at the shoulders and hips), smaller
# finger motions, and small ones of the joints that no fit group moves (twist bones follow
# their limb, face joints); the root's own rotation moves every vertex rigidly, so it is left.
BODY_SCALE, HAND_SCALE, OTHER_SCALE = 0.6, 0.4, 0.2
_BODY_GROUPS = ("torso", "head", "legs", "feet", "arms")


@dataclass(frozen=True)
class Influences:
    """``index`` (V, n) int64 joints, ``weight`` (V, n) float64 rows summing to 1, strongest
    first; vertices with fewer influences pad with joint 0 at weight 0."""

    index: np.ndarray
    weight: np.ndarray


def training_poses(model: BodyModel, n: int = N_POSES, seed: int = FIT_SEED) -> np.ndarray:
    """``n`` random poses ``theta`` (n, J, 3) radians over the body and hand joints."""
    rng = np.random.default_rng(seed)
    scale = np.full(model.n_joints, OTHER_SCALE)  # joints no fit group moves: twist, face
    scale[model.parents < 0] = 0.0
    groups = model.joint_groups
    for g in _BODY_GROUPS:
        scale[list(groups.get(g, []))] = BODY_SCALE
    for g in ("L_hand", "R_hand"):
        scale[list(groups.get(g, []))] = HAND_SCALE
    return rng.normal(size=(n, model.n_joints, 3)) * scale[None, :, None]


def _affine_images(
    model: BodyModel, phi: np.ndarray, poses: np.ndarray, verts: np.ndarray, cand: np.ndarray
) -> np.ndarray:
    """``a`` (P, n, k, 3): vertex ``verts[v]`` moved rigidly by joint ``cand[v, c]`` in pose p."""
    heads = rest_joints(model, phi)
    rest = rest_vertices(model, phi)[verts]  # (n, 3)
    out = np.empty((len(poses), len(verts), cand.shape[1], 3))
    zero = np.zeros(3)
    for p, theta in enumerate(poses):
        rot = lbs.rodrigues(effective_pose(model, theta))
        glob, posed = lbs.forward_kinematics(rot, zero, heads, model.parents)
        local = rest[:, None, :] - heads[cand]  # (n, k, 3)
        out[p] = np.einsum("nkab,nkb->nka", glob[cand], local) + posed[cand]
    return out


def _supports(k: int, n: int) -> list[tuple[int, ...]]:
    return [s for size in range(1, n + 1) for s in itertools.combinations(range(k), size)]


def fit_influences(
    model: BodyModel, phi: np.ndarray, n: int = 4, poses: np.ndarray | None = None
) -> Influences:
    """The best ``n``-influence skinning of every vertex for shape phi (S,) (module docstring).

    Vertices with at most ``n`` influences keep theirs (they are exact already).
    """
    phi = np.asarray(phi, np.float64)
    poses = training_poses(model) if poses is None else np.asarray(poses, np.float64)
    idx, w = _sorted(model.skin_index, model.skin_weight)
    count = (w > 0).sum(axis=1)
    index = np.zeros((model.n_vertices, n), np.int64)
    weight = np.zeros((model.n_vertices, n))
    keep = min(n, idx.shape[1])
    easy = count <= n
    index[easy, :keep], weight[easy, :keep] = idx[easy, :keep], w[easy, :keep]
    hard = np.flatnonzero(~easy)
    if len(hard):
        k = int(count[hard].max())
        cand, cw = idx[hard, :k], w[hard, :k]
        a = _affine_images(model, phi, poses, hard, cand)  # (P, h, k, 3)
        target = np.einsum("phkd,hk->phd", a, cw)
        diff = (a - target[:, :, None, :]).transpose(1, 2, 0, 3).reshape(len(hard), k, -1)
        gram = np.einsum("hkx,hlx->hkl", diff, diff)
        best_cost = np.full(len(hard), np.inf)
        best_w = np.zeros((len(hard), n))
        best_j = np.zeros((len(hard), n), np.int64)
        for s in _supports(k, n):
            cols = list(s)
            valid = (cw[:, cols] > 0).all(axis=1)
            sub = gram[:, cols][:, :, cols]
            ridge = 1e-12 * (np.trace(sub, axis1=1, axis2=2) + 1e-30)
            sub = sub + ridge[:, None, None] * np.eye(len(cols))
            sol = np.linalg.solve(sub, np.ones((len(hard), len(cols), 1)))[:, :, 0]
            total = sol.sum(axis=1)
            ws = sol / total[:, None]
            cost = np.einsum("hk,hkl,hl->h", ws, sub, ws)
            better = valid & (ws >= 0).all(axis=1) & (cost < best_cost)
            best_cost[better] = cost[better]
            best_w[better] = 0.0
            best_w[better, : len(cols)] = ws[better]
            best_j[better] = 0
            best_j[better, : len(cols)] = cand[better][:, cols]
        index[hard], weight[hard] = _sorted(best_j, best_w)
    index = np.where(weight > 0, index, 0)
    return Influences(index, weight / weight.sum(axis=1, keepdims=True))


def _sorted(index: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(-weight, axis=1, kind="stable")
    return np.take_along_axis(index, order, 1), np.take_along_axis(weight, order, 1)


def truncated_influences(model: BodyModel, n: int) -> Influences:
    """The ``n`` strongest influences per vertex, renormalised (what a 4-influence engine
    does with a file that has more), for comparison."""
    idx, w = _sorted(model.skin_index, model.skin_weight.astype(np.float64))
    idx, w = idx[:, :n], w[:, :n]
    w = w / w.sum(axis=1, keepdims=True)
    return Influences(np.where(w > 0, idx, 0), w)


def skin_with(model: BodyModel, params, inf: Influences) -> np.ndarray:
    """Posed vertices ``(V, 3)`` metres of ``params`` (BodyParams) skinned with ``inf``."""
    heads = rest_joints(model, params.phi)
    rot = lbs.rodrigues(effective_pose(model, params.theta))
    glob, posed = lbs.forward_kinematics(rot, np.asarray(params.t, float), heads, model.parents)
    weights = lbs.skinning_weights_matrix(inf.index, inf.weight, model.n_joints)
    rest = rest_vertices(model, params.phi, params.sigma)
    return lbs.skin(rest, weights, glob, posed, heads)
