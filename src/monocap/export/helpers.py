"""Helper joints: exact blends of bones' skinning matrices, so that four influences suffice.

A vertex pulled by more than four joints cannot be skinned exactly by four of them
(:mod:`monocap.export.influences`: 19 mm off at the shoulders on real motion). But its
linear blend ``sum_j w_j M_j`` of the joints' skinning matrices is itself an affine matrix,
which a glTF joint can carry when its animation is baked per frame (:func:`pair_trs`). A
*helper* is such a joint with fixed blend coefficients ``c`` (over the joints, non-negative,
summing to one); a vertex whose weights are close to a convex combination of a few helpers
and joints is then skinned by at most four influences within millimetres.

:func:`fit_helpers` chooses them greedily on a set of poses: starting from the best four
joints per vertex, it takes the vertex that is worst over the poses, adds a helper with that
vertex's exact weights (so it and its neighbours can use it), and refits every vertex the
helper can serve with the best at most four of its own joints and nearby helpers (exact
optimum per vertex over those candidates, as in :mod:`monocap.export.influences`), until
the worst vertex is within ``target_m`` or ``max_helpers`` are made.

A helper may serve a vertex only if its joints are among the vertex's own: then the
vertex's full weights minus a multiple of its four-influence blend are non-negative, which
is what lets one file serve both kinds of reader (:func:`layered`).
"""

from __future__ import annotations

import hashlib
import itertools
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from monocap.body import BodyModel, effective_pose, lbs, rest_joints, rest_vertices
from monocap.export.rig import RigMotion, quaternions_xyzw_many, samples_between

log = logging.getLogger(__name__)

N_INFLUENCES = 4
# Stop when the worst vertex over the fit poses is this close (metres) to the full skinning;
# below the 3 mm promised, since the fit poses are not the poses a file is played with.
TARGET_M = 1.5e-3
MAX_HELPERS = 400
# Helpers tried per vertex besides its own joints (the nearest in the vertex's metric).
NEAR_HELPERS = 6
_TINY = 1e-9  # weights below this are zero (the sets are stored as float32)
# The shipped fit of the default model (tools/fit_helpers.py writes it; a test checks it is
# the current model's).
TABLE_NAME = "helpers_default.npz"


@dataclass(frozen=True)
class HelperFit:
    """Four-influence skinning over joints and helpers.

    ``coeff`` (H, J) float64: each helper's blend coefficients over the joints, rows >= 0
    summing to 1; ``anchor`` (H,) int64: the vertex each helper was made from (its rest
    position places the helper joint); ``index`` (V, 4) int64: influences, ``< J`` a joint,
    ``J + h`` helper h; ``weight`` (V, 4) float64, rows summing to 1, strongest first
    (padding: joint 0 at weight 0).
    """

    coeff: np.ndarray
    anchor: np.ndarray
    index: np.ndarray
    weight: np.ndarray

    def effective_weights(self, n_joints: int) -> np.ndarray:
        """(V, J) float64: the joint weights the four influences amount to."""
        atoms = np.concatenate([np.eye(n_joints), self.coeff])
        return np.einsum("vk,vkj->vj", self.weight, atoms[self.index])


def _sorted(index: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(-weight, axis=1, kind="stable")
    return np.take_along_axis(index, order, 1), np.take_along_axis(weight, order, 1)


def _diffs(
    model: BodyModel,
    phi: np.ndarray,
    poses: np.ndarray,
    verts: np.ndarray,
    cand: np.ndarray,
    cw: np.ndarray,
) -> np.ndarray:
    """``d`` (n, k, 3P) float32: vertex ``verts[i]`` moved by joint ``cand[i, c]`` minus its
    full skinning, in each pose (metres)."""
    heads = rest_joints(model, phi)
    rest = rest_vertices(model, phi)[verts]
    local = rest[:, None, :] - heads[cand]  # (n, k, 3)
    out = np.empty((len(verts), cand.shape[1], len(poses), 3), np.float32)
    zero = np.zeros(3)
    for p, theta in enumerate(poses):
        rot = lbs.rodrigues(effective_pose(model, theta))
        glob, posed = lbs.forward_kinematics(rot, zero, heads, model.parents)
        a = np.einsum("nkab,nkb->nka", glob[cand], local) + posed[cand]
        out[:, :, p] = a - np.einsum("nka,nk->na", a, cw)[:, None, :]
    return out.reshape(len(verts), cand.shape[1], -1)


def _best(
    gram: np.ndarray, valid: np.ndarray, supports: list[tuple[int, ...]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row, the best support (slots) and its convex weights under ``gram`` (n, m, m).

    Returns cost (n,), weights (n, 4), slots (n, 4) (-1 unused); inf cost where no support
    of valid slots has non-negative weights.
    """
    n = len(gram)
    cost = np.full(n, np.inf)
    best_w = np.zeros((n, N_INFLUENCES))
    best_s = np.full((n, N_INFLUENCES), -1, np.int64)
    for s in supports:
        cols = list(s)
        ok = valid[:, cols].all(axis=1)
        if not ok.any():
            continue
        sub = gram[:, cols][:, :, cols]
        ridge = 1e-12 * (np.trace(sub, axis1=1, axis2=2) + 1e-30)
        sub = sub + ridge[:, None, None] * np.eye(len(cols))
        sol = np.linalg.solve(sub, np.ones((n, len(cols), 1)))[:, :, 0]
        ws = sol / sol.sum(axis=1, keepdims=True)
        c = np.einsum("nk,nkl,nl->n", ws, sub, ws)
        better = ok & (ws >= 0).all(axis=1) & (c < cost)
        cost[better] = c[better]
        best_w[better] = 0.0
        best_w[better, : len(cols)] = ws[better]
        best_s[better] = -1
        best_s[better, : len(cols)] = cols
    return cost, best_w, best_s


def _supports(m: int, must: int | None = None) -> list[tuple[int, ...]]:
    """Slot sets of size 1..4 out of ``m`` (those containing ``must`` if given)."""
    out = []
    for size in range(1, N_INFLUENCES + 1):
        for s in itertools.combinations(range(m), size):
            if must is None or must in s:
                out.append(s)
    return out


@dataclass
class _State:
    """The hard vertices' current best: per row its atoms as coefficients over its own
    joint slots, their weights, ids (joint, or ``J + h`` for helper h) and cost."""

    cand: np.ndarray  # (n, k) joints in each row's slots
    cw: np.ndarray  # (n, k) the full weights in slots
    own: np.ndarray  # (n, k) slot is one of the vertex's joints
    gram: np.ndarray  # (n, k, k) float64
    d: np.ndarray  # (n, k, 3P) float32
    cost: np.ndarray  # (n,)
    weight: np.ndarray  # (n, 4)
    atoms: np.ndarray  # (n, 4, k)
    ids: np.ndarray  # (n, 4), -1 unused

    def worst(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows),) the largest distance over the poses to the full skinning, metres."""
        blend = np.einsum("ni,nik->nk", self.weight[rows], self.atoms[rows])
        e = np.einsum("nk,nkx->nx", blend, self.d[rows]).reshape(len(rows), -1, 3)
        return np.linalg.norm(e, axis=2).max(axis=1)

    def take(self, rows: np.ndarray, cost, weight, slots, c_mat, ids) -> None:
        """Adopt the solutions (cost, weight, slots over ``c_mat``'s atoms) that are better."""
        better = cost < self.cost[rows]
        for i in np.flatnonzero(better):
            r = rows[i]
            self.cost[r], self.weight[r] = cost[i], weight[i]
            self.atoms[r] = 0.0
            self.ids[r] = -1
            for j, s in enumerate(slots[i]):
                if s >= 0:
                    self.atoms[r, j] = c_mat[i, s]
                    self.ids[r, j] = ids[i, s]


def fit_helpers(
    model: BodyModel,
    phi: np.ndarray,
    poses: np.ndarray,
    target_m: float = TARGET_M,
    max_helpers: int = MAX_HELPERS,
) -> HelperFit:
    """Helpers and four influences per vertex for shape phi (S,), fitted on ``poses``
    (P, J, 3) radians (module docstring)."""
    phi = np.asarray(phi, np.float64)
    poses = np.asarray(poses, np.float64)
    n_j, n_v = model.n_joints, model.n_vertices
    idx, w = _sorted(model.skin_index.astype(np.int64), model.skin_weight.astype(np.float64))
    w = w / w.sum(axis=1, keepdims=True)
    count = (w > 0).sum(axis=1)
    index = np.zeros((n_v, N_INFLUENCES), np.int64)
    weight = np.zeros((n_v, N_INFLUENCES))
    keep = min(N_INFLUENCES, idx.shape[1])
    easy = count <= N_INFLUENCES
    index[easy, :keep], weight[easy, :keep] = idx[easy, :keep], w[easy, :keep]
    hard = np.flatnonzero(~easy)
    coeff: list[np.ndarray] = []
    anchor: list[int] = []
    if len(hard):
        st = _start(model, phi, poses, hard, idx, w, count)
        err = st.worst(np.arange(len(hard)))
        members: list[np.ndarray] = []  # per helper, the hard rows it may serve
        local: list[np.ndarray] = []  # per helper, its coefficients in those rows' slots
        while len(coeff) < max_helpers:
            v = int(np.argmax(err))
            if err[v] <= target_m:
                break
            c = np.zeros(n_j)
            c[st.cand[v][st.own[v]]] = st.cw[v][st.own[v]]
            serve, lc = _servable(st, c)
            coeff.append(c)
            anchor.append(int(hard[v]))
            members.append(serve)
            local.append(lc)
            _refit(st, len(coeff) - 1, members, local, n_j)
            err[serve] = st.worst(serve)
        log.info(
            "helpers: %d for %d vertices with more than %d influences; worst %.2f mm on %d poses",
            len(coeff),
            len(hard),
            N_INFLUENCES,
            1000 * err.max(),
            len(poses),
        )
        hi, hw = _sorted(st.ids, st.weight)
        index[hard] = np.where(hw > 0, hi, 0)
        weight[hard] = hw
    weight = weight / weight.sum(axis=1, keepdims=True)
    return HelperFit(
        coeff=np.array(coeff).reshape(-1, n_j),
        anchor=np.array(anchor, np.int64),
        index=index,
        weight=weight,
    )


def _start(model, phi, poses, hard, idx, w, count) -> _State:
    """The hard vertices' pose differences and their best four joints (no helper yet)."""
    k = int(count[hard].max())
    cand, cw = idx[hard, :k], w[hard, :k]
    own = cw > 0
    d = _diffs(model, phi, poses, hard, cand, cw)
    gram = np.einsum("hkx,hlx->hkl", d, d, dtype=np.float64)
    cost, sw, slots = _best(gram, own, _supports(k))
    n = len(hard)
    c_mat = np.broadcast_to(np.eye(k), (n, k, k))
    st = _State(
        cand,
        cw,
        own,
        gram,
        d,
        np.full(n, np.inf),
        np.zeros((n, N_INFLUENCES)),
        np.zeros((n, N_INFLUENCES, k)),
        np.full((n, N_INFLUENCES), -1, np.int64),
    )
    st.take(np.arange(n), cost, sw, slots, c_mat, cand)
    return st


def _servable(st: _State, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows whose own joints include all of ``c``'s (J,), and ``c`` in their slots."""
    joints = np.flatnonzero(c > 0)
    hit = np.zeros(st.own.shape, bool)
    for j in joints:
        hit |= (st.cand == j) & st.own
    serve = np.flatnonzero(hit.sum(axis=1) == len(joints))
    lc = np.zeros((len(serve), st.cand.shape[1]))
    for j in joints:
        lc += ((st.cand[serve] == j) & st.own[serve]) * c[j]
    return serve, lc


def _refit(st: _State, h: int, members, local, n_j: int) -> None:
    """Refit the rows helper ``h`` serves with supports that contain it: its own joints
    and the :data:`NEAR_HELPERS` nearest earlier helpers that serve it are the others."""
    serve = members[h]
    if not len(serve):
        return
    n, k = len(serve), st.cand.shape[1]
    m = k + NEAR_HELPERS + 1
    c_mat = np.zeros((n, m, k))
    c_mat[:, :k, :] = np.eye(k)
    valid = np.zeros((n, m), bool)
    valid[:, :k] = st.own[serve]
    ids = np.full((n, m), -1, np.int64)
    ids[:, :k] = st.cand[serve]
    gram = st.gram[serve]
    pos = np.full(int(serve.max()) + 1, -1)
    pos[serve] = np.arange(n)
    # Earlier helpers serving each row, with their coefficients and cost when used alone.
    found: list[list[tuple[float, int, np.ndarray]]] = [[] for _ in range(n)]
    for g in range(h):
        mem = members[g]
        inside = mem[mem <= serve.max()]
        at = np.flatnonzero(pos[inside] >= 0) if len(inside) else inside
        for i_m in at:
            i = int(pos[mem[i_m]])
            dev = local[g][i_m] - st.cw[serve[i]]
            found[i].append((float(dev @ gram[i] @ dev), g, local[g][i_m]))
    for i, lst in enumerate(found):
        for s_i, (_, g, lc) in enumerate(sorted(lst, key=lambda t: t[0])[:NEAR_HELPERS]):
            c_mat[i, k + s_i] = lc
            valid[i, k + s_i] = True
            ids[i, k + s_i] = n_j + g
    c_mat[:, m - 1] = local[h]
    valid[:, m - 1] = True
    ids[:, m - 1] = n_j + h
    g_atoms = np.einsum("nak,nkl,nbl->nab", c_mat, gram, c_mat)
    cost, weight, slots = _best(g_atoms, valid, _supports(m, must=m - 1))
    st.take(serve, cost, weight, slots, c_mat, ids)


@dataclass(frozen=True)
class Layers:
    """What a glTF file stores: ``index`` / ``weight`` (V, 4L) over the skin's joints (the
    model's J joints, then the H helpers, then the copies), set 0 (columns 0-3) the four
    influences scaled by ``alpha`` (V,), the other sets the rest of the full weights; a
    reader of every set gets exactly the full skinning, one of set 0 alone (renormalising
    it) the four influences. ``copies`` (C,) int64: joints that set 0 uses and the rest
    also needs, skinned by a copy joint (a child of the joint with no transform of its own),
    since a joint may appear only once among a vertex's influences."""

    index: np.ndarray
    weight: np.ndarray
    alpha: np.ndarray
    copies: np.ndarray


def layered(fit: HelperFit, skin_index: np.ndarray, skin_weight: np.ndarray) -> Layers:
    """Both kinds of reader in one set of attributes (see :class:`Layers`).

    Per vertex, with ``a`` the joint weights its four influences amount to and ``w`` its
    full weights: ``alpha = min_j w_j / a_j`` over ``a_j > 0`` (at most 1), set 0 holds the
    four influences times ``alpha`` and the rest holds ``w - alpha a >= 0``: all sets sum to
    ``w`` exactly. Helpers only serve vertices that have all their joints, so ``alpha > 0``.
    """
    n_v, n_j = skin_index.shape[0], fit.coeff.shape[1]
    full = np.zeros((n_v, n_j))
    np.add.at(
        full,
        (np.repeat(np.arange(n_v), skin_index.shape[1]), skin_index.ravel()),
        skin_weight.astype(np.float64).ravel(),
    )
    full /= full.sum(axis=1, keepdims=True)
    eff = fit.effective_weights(n_j)
    used = eff > _TINY
    ratio = np.where(used, full / np.where(used, eff, 1.0), np.inf)
    alpha = np.minimum(ratio.min(axis=1), 1.0)
    if (alpha <= 0).any():
        raise ValueError("a helper serves a vertex without all of its joints")
    rest = full - alpha[:, None] * eff
    rest[rest < _TINY] = 0.0
    set0_w = fit.weight * alpha[:, None]
    set0_i = fit.index.copy()
    # A joint in set 0 that the rest needs as well goes through its copy.
    direct = (set0_i < n_j) & (fit.weight > 0)
    rows, cols = np.nonzero(direct)
    clash = rest[rows, set0_i[rows, cols]] > 0
    copies = np.unique(set0_i[rows[clash], cols[clash]])
    copy_of = np.full(n_j, -1, np.int64)
    copy_of[copies] = n_j + len(fit.coeff) + np.arange(len(copies))
    r, c = rows[clash], cols[clash]
    set0_i[r, c] = copy_of[set0_i[r, c]]
    order = np.argsort(-rest, axis=1, kind="stable")
    n_rest = int((rest > 0).sum(axis=1).max())
    width = -(-n_rest // N_INFLUENCES) * N_INFLUENCES
    rest_i = order[:, :width]
    rest_w = np.take_along_axis(rest, rest_i, axis=1)
    rest_i = np.where(rest_w > 0, rest_i, 0)
    set0_i = np.where(set0_w > 0, set0_i, 0)
    return Layers(
        index=np.concatenate([set0_i, rest_i], axis=1),
        weight=np.concatenate([set0_w, rest_w], axis=1),
        alpha=alpha,
        copies=copies,
    )


@dataclass(frozen=True)
class HelperMotion:
    """Each helper as three glTF nodes, per frame (Y-up metres, quaternions x, y, z, w as
    float32, signs continuous from key to key):

    - ``helper_NNN_turn`` hangs from joint ``parent`` (H,) with ``translation`` (F, H, 3)
      and rotation ``turn`` (F, H, 4), the polar rotation ``R`` of the blend relative to
      the parent;
    - its child ``helper_NNN_scale`` has rotation ``axes`` (F, H, 4) ``V`` and ``scale``
      (F, H, 3) ``s``;
    - its child ``helper_NNN`` (the skin joint) has the rotation ``V^T``, the conjugate of
      ``axes`` (:meth:`inner`).

    The three make ``R V diag(s) V^T``: the blend's polar factors, rotation times symmetric
    stretch. Slerping a rotation's inverse gives the inverse of its slerp, so between keys
    the last two nodes stay a symmetric stretch whatever their axes do, and the rotation,
    which is well defined wherever the blend is, is interpolated on its own: no jump of
    singular axes can turn the mesh. ``rest`` (H, 3): the anchors (inverse bind matrix, a
    translation by ``-rest``).
    """

    parent: np.ndarray
    rest: np.ndarray
    translation: np.ndarray
    turn: np.ndarray
    axes: np.ndarray
    scale: np.ndarray

    def inner(self) -> np.ndarray:
        """(F, H, 4) the skin joints' rotations ``V^T`` (conjugates of ``axes``)."""
        return self.axes * np.array([-1, -1, -1, 1], np.float32)


def blend_matrices(
    glob_rot: np.ndarray, glob_pos: np.ndarray, rest_heads: np.ndarray, coeff: np.ndarray
) -> np.ndarray:
    """(F, H, 3, 4) affine blends ``sum_j c_hj [R_j | x_j - R_j h_j]`` of the joints' skinning
    matrices, from global rotations (F, J, 3, 3), posed heads (F, J, 3) and rest heads (J, 3)."""
    n_f, n_j = glob_rot.shape[:2]
    trans = glob_pos - (glob_rot @ rest_heads[:, :, None])[..., 0]
    mats = np.concatenate([glob_rot, trans[..., None]], axis=-1)  # (F, J, 3, 4)
    flat = np.swapaxes(mats, 0, 1).reshape(n_j, -1)  # (J, F * 12): one matrix product
    return np.swapaxes((coeff @ flat).reshape(len(coeff), n_f, 3, 4), 0, 1)


def _det3(m: np.ndarray) -> np.ndarray:
    """Determinants of (..., 3, 3) matrices, written out (cheaper than LU for 3x3)."""
    return (
        m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
        - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
        + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0])
    )


# The pivot's pull toward the helper's anchor vertex, relative to the mean of the pivot
# problem's eigenvalues: only where the blend leaves a direction free (a hinge's axis).
PIVOT_RIDGE = 1e-3


def pivots(coeff: np.ndarray, anchors: np.ndarray, motion: RigMotion) -> np.ndarray:
    """(H, 3) the point each helper ``coeff`` (H, J) turns about, Y-up metres: the rest
    point whose blended position, seen from the helper's parent joint, moves least (least
    squares over ``motion``'s frames, pulled toward ``anchors`` (H, 3) by
    :data:`PIVOT_RIDGE`).

    Players interpolate a node's translation linearly; the helper's outer node is
    translated to where its blend takes this point, so the less that moves the less there
    is to interpolate: a blend of a joint and its child keeps the child's head fixed in the
    parent's frame, and turning about it is the nodes' rotation, which players slerp.
    """
    glob_rot, glob_pos = motion.global_transforms()
    blend = blend_matrices(glob_rot, glob_pos, motion.rest_heads, coeff)  # (P, H, 3, 4)
    parent = helper_parents(coeff)
    rp = glob_rot[:, parent]
    m = np.einsum("phba,phbc->phac", rp, blend[..., :3])
    b = np.einsum("phba,phb->pha", rp, blend[..., 3] - glob_pos[:, parent])
    dm, db = m - m.mean(axis=0), b - b.mean(axis=0)
    ata = np.einsum("phab,phac->hbc", dm, dm)
    atb = -np.einsum("phab,pha->hb", dm, db)
    lam = PIVOT_RIDGE * np.trace(ata, axis1=1, axis2=2) / 3 + 1e-12
    eye = np.eye(3)[None]
    rhs = atb + lam[:, None] * anchors
    return np.linalg.solve(ata + lam[:, None, None] * eye, rhs[..., None])[..., 0]


# Frames baked at a time: the working memory is this many frames' blends and factors,
# whatever the capture's length.
BAKE_CHUNK = 256


class BlendCollapse(ValueError):
    """A helper's blend has no TRS form in some frame (its joints turn opposite ways)."""


def helper_parents(coeff: np.ndarray) -> np.ndarray:
    """(H,) int64: the joint each helper ``coeff`` (H, J) hangs from, the one its blend
    leans on most."""
    return np.argmax(coeff, axis=1).astype(np.int64)


def bake(coeff: np.ndarray, rest: np.ndarray, motion: RigMotion) -> HelperMotion:
    """:func:`bake_chunks` of the whole motion in one :class:`HelperMotion`."""
    parts = [m for _, m in bake_chunks(coeff, rest, motion)]
    n_h = len(coeff)

    def cat(name: str, width: int) -> np.ndarray:
        arrays = [getattr(m, name) for m in parts]
        return np.concatenate(arrays) if arrays else np.zeros((0, n_h, width), np.float32)

    return HelperMotion(
        parent=helper_parents(coeff),
        rest=rest,
        translation=cat("translation", 3),
        turn=cat("turn", 4),
        axes=cat("axes", 4),
        scale=cat("scale", 3),
    )


def bake_chunks(
    coeff: np.ndarray,
    rest: np.ndarray,
    motion: RigMotion,
    chunk: int = BAKE_CHUNK,
    per_key: int = 1,
) -> Iterator[tuple[slice, HelperMotion]]:
    """The three nodes of each helper ``coeff`` (H, J) placed at ``rest`` (H, 3) for
    ``motion`` (Y-up), ``chunk`` frames at a time: (samples, their :class:`HelperMotion`),
    sampled ``per_key`` times per key interval as players show the joints there
    (:func:`monocap.export.rig.samples_between`; sample ``f * per_key`` is key ``f``).

    The outer node's local matrix ``L = W_p^-1 A T(rest)`` (``W_p`` the parent joint's world
    transform, ``A`` the blend) has the linear part ``U diag(s) V^T`` (SVD): turn
    ``R = U V^T``, axes ``V`` a proper rotation, kept continuous from frame to frame (the
    signed permutation of its columns nearest the previous frame's, and in repeated
    singular values the previous axes), quaternion signs continuous across chunks too.
    :class:`BlendCollapse` where a blend is degenerate.
    """
    n_f, n_h = motion.rotations.shape[0], len(coeff)
    parent = helper_parents(coeff)
    prev_v = np.broadcast_to(np.eye(3), (n_h, 3, 3)).copy()
    prev_q: tuple[np.ndarray, np.ndarray] | None = None
    for f0 in range(0, n_f, chunk):
        keys = slice(f0, min(n_f, f0 + chunk))
        sampled = samples_between(motion, keys, per_key) if per_key > 1 else None
        if sampled is None:
            part = keys
            glob_rot, glob_pos = motion.global_transforms(part)
        else:
            part = slice(f0 * per_key, f0 * per_key + len(sampled.times))
            glob_rot, glob_pos = sampled.global_transforms()
        blend = blend_matrices(glob_rot, glob_pos, motion.rest_heads, coeff)  # (C, H, 3, 4)
        rp_t = np.swapaxes(glob_rot[:, parent], -1, -2)  # (C, H, 3, 3) parents' inverses
        lin = rp_t @ blend[..., :3]
        if (_det3(lin) <= 1e-6).any():
            raise BlendCollapse("a helper's blend collapses (its joints turn opposite ways)")
        moved = (blend[..., :3] @ rest[:, :, None])[..., 0] + blend[..., 3]
        trans = (rp_t @ (moved - glob_pos[:, parent])[..., None])[..., 0]
        # Polar factors from the eigen-decomposition of lin^T lin = V diag(s^2) V^T (a
        # symmetric 3x3 problem, cheaper than the SVD): turn = lin V diag(1/s) V^T.
        lam, v = np.linalg.eigh(np.swapaxes(lin, -1, -2) @ lin)
        s = np.sqrt(np.maximum(lam, 1e-300))
        turn = lin @ (v / s[..., None, :]) @ np.swapaxes(v, -1, -2)
        for f in range(len(v)):
            v[f], s[f] = _align(v[f], s[f], prev_v)
            prev_v = v[f]
        q_turn, q_axes = quaternions_xyzw_many(turn), quaternions_xyzw_many(v)
        if prev_q is not None:
            # The first key of a chunk takes the short way from the last of the one before.
            q_turn *= np.where(np.einsum("hc,hc->h", q_turn[0], prev_q[0]) < 0, -1.0, 1.0)[
                None, :, None
            ]
            q_axes *= np.where(np.einsum("hc,hc->h", q_axes[0], prev_q[1]) < 0, -1.0, 1.0)[
                None, :, None
            ]
        prev_q = q_turn[-1], q_axes[-1]
        yield (
            part,
            HelperMotion(
                parent=parent,
                rest=rest,
                translation=trans.astype(np.float32),
                turn=q_turn.astype(np.float32),
                axes=q_axes.astype(np.float32),
                scale=s.astype(np.float32),
            ),
        )


# The 48 signed permutations of the axes, and their determinants.
_SIGNED = np.array(
    [
        np.eye(3)[list(p)].T @ np.diag(g)
        for p in itertools.permutations(range(3))
        for g in itertools.product((1.0, -1.0), repeat=3)
    ]
)
_SIGNED_DET = np.round(np.linalg.det(_SIGNED))
_SIGNED_FLAT = _SIGNED.reshape(len(_SIGNED), 9).T  # (9, 48): scores as one product
# Column c of v @ m is column _SIGNED_SOURCE[m, c] of v (signed): s permutes alike.
_SIGNED_SOURCE = np.argmax(np.abs(_SIGNED), axis=1)
_DEGENERATE = 1e-7  # singular values this close are one (relative): their axes are free


def _align(v: np.ndarray, s: np.ndarray, prev_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-axes ``v`` (H, 3, 3) of ``V diag(s) V^T`` with their values ``s`` (H, 3),
    rewritten as the proper rotation nearest the previous frame's axes: a signed
    permutation of the columns (``s`` permuted alike), then in repeated values a rotation
    of their axes onto the previous ones. The stretch they make is unchanged."""
    n_h = len(v)
    score = (np.swapaxes(v, 1, 2) @ prev_v).reshape(n_h, 9) @ _SIGNED_FLAT
    ok = (_det3(v) > 0)[:, None] == (_SIGNED_DET > 0)[None, :]
    pick = np.argmax(np.where(ok, score, -np.inf), axis=1)
    out_v = v @ _SIGNED[pick]
    out_s = np.take_along_axis(s, _SIGNED_SOURCE[pick], axis=1)
    top = _DEGENERATE * out_s.max(axis=1)
    tied = (
        (np.abs(out_s[:, 0] - out_s[:, 1]) <= top)
        | (np.abs(out_s[:, 1] - out_s[:, 2]) <= top)
        | (np.abs(out_s[:, 0] - out_s[:, 2]) <= top)
    )
    for i in np.flatnonzero(tied):
        for a in range(3):
            cols = [
                c
                for c in range(3)
                if abs(out_s[i, c] - out_s[i, a]) <= _DEGENERATE * out_s[i].max()
            ]
            if len(cols) < 2:
                continue
            uu, _, ww = np.linalg.svd(out_v[i][:, cols].T @ prev_v[i][:, cols])
            z = uu @ ww
            if np.linalg.det(z) < 0:
                uu[:, -1] *= -1
                z = uu @ ww
            out_v[i][:, cols] = out_v[i][:, cols] @ z
    return out_v, out_s


def model_key(model: BodyModel) -> str:
    """A digest of what the helper fit reads from a model (rest mesh, skeleton, skinning,
    joint coupling, fit groups): a shipped table applies to a model with the same key."""
    h = hashlib.sha256()
    for arr in (
        model.template,
        model.shape_basis,
        model.joints_template,
        model.joints_shape_basis,
        model.parents,
        model.skin_index,
        model.skin_weight,
        model.coupling_dst,
        model.coupling_src,
        model.coupling_matrix,
    ):
        a = np.ascontiguousarray(arr)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    h.update(repr(sorted((k, tuple(v)) for k, v in model.joint_groups.items())).encode())
    h.update(f"{N_INFLUENCES} {TARGET_M} {MAX_HELPERS} {NEAR_HELPERS}".encode())
    return h.hexdigest()[:32]


def save_table(path: Path, model: BodyModel, fit: HelperFit) -> None:
    """Write ``fit`` for ``model`` (.npz, no pickles): helpers, and the four influences of the
    vertices that have more than four joints (the others keep theirs)."""
    hard = np.flatnonzero((model.skin_weight > 0).sum(axis=1) > N_INFLUENCES)
    np.savez_compressed(
        path,
        model_key=np.asarray(model_key(model)),
        coeff=fit.coeff.astype(np.float64),
        anchor=fit.anchor.astype(np.int64),
        vertices=hard.astype(np.int64),
        index=fit.index[hard].astype(np.int16),
        weight=fit.weight[hard].astype(np.float64),
    )


def _read_table(path: Path, model: BodyModel) -> HelperFit | None:
    with np.load(path, allow_pickle=False) as z:
        if str(z["model_key"]) != model_key(model):
            return None
        base = _plain_four(model)
        index, weight = base.index.copy(), base.weight.copy()
        index[z["vertices"]] = z["index"].astype(np.int64)
        weight[z["vertices"]] = z["weight"]
        return HelperFit(z["coeff"], z["anchor"], index, weight)


def _plain_four(model: BodyModel) -> HelperFit:
    """Vertices with at most four joints keep them; the others are filled in by the table."""
    idx, w = _sorted(model.skin_index.astype(np.int64), model.skin_weight.astype(np.float64))
    idx, w = idx[:, :N_INFLUENCES], w[:, :N_INFLUENCES] / w.sum(axis=1, keepdims=True)
    return HelperFit(np.zeros((0, model.n_joints)), np.zeros(0, np.int64), idx, w)


_FITS: dict[str, HelperFit] = {}  # per model key, this process's fits


def _fit_for(model: BodyModel) -> HelperFit:
    from monocap.export.influences import training_poses

    table = resources.files("monocap.data") / TABLE_NAME
    if table.is_file():
        found = _read_table(Path(str(table)), model)
        if found is not None:
            return found
    log.info("no shipped helper table for model %s: fitting helpers (about a minute)", model.name)
    return fit_helpers(model, np.zeros(model.n_shape), training_poses(model))


def helper_table(model: BodyModel) -> HelperFit:
    """The helpers of ``model``: the shipped table when it is this model's, else fitted on
    the generic poses at the mean shape (once per process)."""
    key = model_key(model)
    if key not in _FITS:
        _FITS[key] = _fit_for(model)
    return _FITS[key]
