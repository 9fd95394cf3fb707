"""Keypoints-only forward and its analytic Jacobian, without skinning all V vertices.

A :class:`PointSet` is any list of K points, each a fixed linear combination of rest vertices
and joint heads (the model's keypoint groups, or an arbitrary vertex subset for the refiner).
Skinning makes each point a sum over (point, bone) *pairs*: pair ``q`` with bone ``j``,
weight ``a_q`` and weighted rest point ``m_q(phi, sigma)`` contributes
``c_q = G_j (m_q - a_q h_j) + a_q w_j``. Rotating joint ``i`` by a small world angle ``omega``
moves every pair below ``i`` by ``omega x (c_q - a_q w_i)``, which gives d/dtheta in closed form;
d/dphi and d/dsigma follow from the telescoped form
``p_k = sum_q G_j m_q + (sum_q a_q) t + sum_n B_kn (G_parent(n) - G_n) h_n``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from monocap.body import lbs
from monocap.body.forward import effective_pose, rest_joints
from monocap.body.model import BodyModel, BodyParams
from monocap.errors import UsageError


@dataclasses.dataclass(frozen=True)
class UnitRowSums:
    """``mat @ x`` for a CSR matrix ``mat`` (R, C) whose stored entries are all 1, with the
    values scipy's kernel gives (each row: 0.0 plus its stored columns' rows of ``x``, in
    stored order) in a few whole-array steps instead of a sparse product's overhead.

    ``slots`` (m, R): the s-th stored column of each row, ``n_cols`` (a zero row appended
    to ``x``) where a row has fewer than s + 1."""

    slots: np.ndarray
    n_cols: int

    @staticmethod
    def of(mat: sp.csr_matrix) -> UnitRowSums:
        if not np.all(mat.data == 1.0):
            raise ValueError("UnitRowSums needs a matrix of ones")
        counts = np.diff(mat.indptr)
        m = int(counts.max(initial=0))
        slots = np.full((m, mat.shape[0]), mat.shape[1], dtype=np.int64)
        for s in range(m):
            rows = np.flatnonzero(counts > s)
            slots[s, rows] = mat.indices[mat.indptr[rows] + s]
        return UnitRowSums(slots, int(mat.shape[1]))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``mat @ x`` for ``x`` (C, F) -> (R, F)."""
        n_rows = self.slots.shape[1]
        if not len(self.slots):
            return np.zeros((n_rows,) + x.shape[1:])
        xp = np.concatenate([x, np.zeros((1,) + x.shape[1:])])
        y = 0.0 + xp[self.slots[0]]
        for slot in self.slots[1:]:
            y += xp[slot]  # a padded slot adds +0.0, which leaves a sum from 0.0 unchanged
        return y


@dataclasses.dataclass(frozen=True)
class PointSet:
    """K model points as (point, bone) pairs; see the module docstring."""

    names: tuple[str, ...]
    pair_kp: np.ndarray  # (Q,) int64
    pair_bone: np.ndarray  # (Q,) int64
    pair_a: np.ndarray  # (Q,) float64
    m0: np.ndarray  # (Q, 3) metres
    dm_phi: np.ndarray  # (Q, 3, S)
    expr_pairs: np.ndarray  # (Qe,) int64, pairs moved by expressions
    dm_sigma: np.ndarray  # (Qe, 3, E)
    gather: sp.csr_matrix  # (K, Q) sums pairs into points
    chain: np.ndarray  # (n,) joints that any pair's bone descends from (or is)
    B: np.ndarray  # (K, n) sum of a over pairs whose bone is in the subtree of chain[n]
    expr_gather: sp.csr_matrix  # (K, Qe) gather restricted to expr_pairs
    point_weight: np.ndarray  # (K,) sum of each point's weights (1 for a proper average)

    @property
    def n_points(self) -> int:
        return len(self.names)

    @functools.cached_property
    def gather_sums(self) -> UnitRowSums:
        """:attr:`gather` as :class:`UnitRowSums` (the per-evaluation products)."""
        return UnitRowSums.of(self.gather)

    @functools.cached_property
    def expr_gather_sums(self) -> UnitRowSums:
        return UnitRowSums.of(self.expr_gather)


def _build(model: BodyModel, names, kp, vidx, vw, jkp, jidx, jw) -> PointSet:
    heads_basis = model.joints_shape_basis
    # Vertex terms expand over the vertex's skinning bones.
    nz = model.skin_weight[vidx] > 0  # (Nv, k)
    rows, cols = np.nonzero(nz)
    t_kp = kp[rows]
    t_vert = vidx[rows]
    t_bone = model.skin_index[vidx][rows, cols]
    t_a = vw[rows] * model.skin_weight[vidx][rows, cols]
    all_kp = np.concatenate([t_kp, jkp]).astype(np.int64)
    all_bone = np.concatenate([t_bone, jidx]).astype(np.int64)
    all_a = np.concatenate([t_a, jw])
    m0 = np.concatenate(
        [t_a[:, None] * model.template[t_vert], jw[:, None] * model.joints_template[jidx]]
    )
    dphi = np.concatenate(
        [t_a[:, None, None] * model.shape_basis[t_vert], jw[:, None, None] * heads_basis[jidx]]
    )
    # Expressions only move vertex terms on face vertices.
    expr_pos = np.full(model.n_vertices, -1, dtype=np.int64)
    expr_pos[model.expr_vertices] = np.arange(len(model.expr_vertices))
    pos = expr_pos[t_vert]
    has_e = pos >= 0
    dsig_terms = t_a[has_e, None, None] * model.expr_basis[pos[has_e]]
    term_e = np.flatnonzero(has_e)
    # Merge terms that share (point, bone) into one pair.
    key = all_kp * model.n_joints + all_bone
    uniq, inv = np.unique(key, return_inverse=True)
    n_q = len(uniq)

    def merge(values: np.ndarray) -> np.ndarray:
        out = np.zeros((n_q,) + values.shape[1:])
        np.add.at(out, inv, values)
        return out

    pair_kp, pair_bone = uniq // model.n_joints, uniq % model.n_joints
    dsig_full = np.zeros((n_q, 3, model.n_expr))
    np.add.at(dsig_full, inv[term_e], dsig_terms)
    expr_pairs = np.flatnonzero(np.abs(dsig_full).reshape(n_q, -1).max(axis=1, initial=0) > 0)
    return _assemble(
        model, names, pair_kp, pair_bone, merge(all_a), merge(m0), merge(dphi), expr_pairs,
        dsig_full[expr_pairs],
    )  # fmt: skip


def _assemble(
    model: BodyModel, names, pair_kp, pair_bone, a, m0, dm_phi, expr_pairs, dm_sigma
) -> PointSet:
    """A :class:`PointSet` from its pairs (sorted by point), with the sums derived from them."""
    n_k, n_q = len(names), len(pair_kp)
    gather = sp.csr_matrix((np.ones(n_q), (pair_kp, np.arange(n_q))), shape=(n_k, n_q))
    sub = model.subtree[:, pair_bone]  # (J, Q)
    chain = np.flatnonzero(sub.any(axis=1))
    B = np.asarray(gather @ (sub[chain].T * a[:, None]))  # (K, n)
    return PointSet(
        names=tuple(names),
        pair_kp=pair_kp,
        pair_bone=pair_bone,
        pair_a=a,
        m0=m0,
        dm_phi=dm_phi,
        expr_pairs=expr_pairs,
        dm_sigma=dm_sigma,
        gather=gather,
        chain=chain,
        B=B,
        expr_gather=sp.csr_matrix(gather[:, expr_pairs]),
        point_weight=np.asarray(gather @ a),
    )


def subset(model: BodyModel, points: PointSet, rows: Sequence[int]) -> PointSet:
    """The points ``rows`` (increasing indices) of ``points`` as a point set of their own: the
    same pairs in the same order, so each point and its Jacobian row come out the same."""
    rows = np.asarray(rows, dtype=np.int64)
    if len(rows) and (np.any(np.diff(rows) <= 0) or rows[0] < 0 or rows[-1] >= points.n_points):
        raise ValueError("subset rows must be increasing indices of the point set")
    new_kp = np.full(points.n_points, -1, dtype=np.int64)
    new_kp[rows] = np.arange(len(rows))
    keep = np.flatnonzero(new_kp[points.pair_kp] >= 0)
    new_pair = np.full(len(points.pair_kp), -1, dtype=np.int64)
    new_pair[keep] = np.arange(len(keep))
    e_new = new_pair[points.expr_pairs]
    e_kept = e_new >= 0
    return _assemble(
        model, [points.names[r] for r in rows], new_kp[points.pair_kp[keep]],
        points.pair_bone[keep], points.pair_a[keep], points.m0[keep], points.dm_phi[keep],
        e_new[e_kept], points.dm_sigma[e_kept],
    )  # fmt: skip


def point_set(model: BodyModel, groups: Sequence[str]) -> PointSet:
    """The model keypoints of the named groups (``model.keypoints``), concatenated in order."""
    parts = []
    offset = 0
    for g in groups:
        if g not in model.keypoints:
            raise UsageError(f"model {model.name!r} has no keypoint group {g!r}")
        kp = model.keypoints[g]
        parts.append((kp, offset))
        offset += len(kp.names)
    names = [n for kp, _ in parts for n in kp.names]
    cat = np.concatenate
    return _build(
        model,
        names,
        cat([kp.vertex_kp + o for kp, o in parts]),
        cat([kp.vertex_index for kp, _ in parts]),
        cat([kp.vertex_weight for kp, _ in parts]),
        cat([kp.joint_kp + o for kp, o in parts]),
        cat([kp.joint_index for kp, _ in parts]),
        cat([kp.joint_weight for kp, _ in parts]),
    )


def vertex_point_set(model: BodyModel, vertices: np.ndarray) -> PointSet:
    """One point per listed vertex (e.g. the refiner's tracked surface vertices)."""
    vertices = np.asarray(vertices, dtype=np.int64)
    n = len(vertices)
    empty_i, empty_f = np.zeros(0, np.int64), np.zeros(0)
    return _build(
        model,
        [f"v{v}" for v in vertices],
        np.arange(n),
        vertices,
        np.ones(n),
        empty_i,
        empty_i,
        empty_f,
    )


@dataclasses.dataclass(frozen=True)
class ParamLayout:
    """Which parameters are free, and their order in the flat vector the fitter solves for:
    ``[theta of each free joint (3 each), t (3), phi (S), sigma (E)]``, absent parts skipped."""

    joints: tuple[int, ...]
    translation: bool
    n_shape: int
    n_expr: int

    @property
    def size(self) -> int:
        return 3 * len(self.joints) + 3 * self.translation + self.n_shape + self.n_expr

    @property
    def t_slice(self) -> slice:
        start = 3 * len(self.joints)
        return slice(start, start + 3 * self.translation)

    @property
    def phi_slice(self) -> slice:
        start = self.t_slice.stop
        return slice(start, start + self.n_shape)

    @property
    def sigma_slice(self) -> slice:
        start = self.phi_slice.stop
        return slice(start, start + self.n_expr)

    def pack(self, params: BodyParams) -> np.ndarray:
        """The free parameters of ``params`` as a flat ``(N,)`` vector."""
        parts = [np.asarray(params.theta)[list(self.joints)].reshape(-1)]
        if self.translation:
            parts.append(np.asarray(params.t, float))
        parts.append(np.asarray(params.phi, float)[: self.n_shape])
        parts.append(np.asarray(params.sigma, float)[: self.n_expr])
        return np.concatenate(parts)

    @functools.cached_property
    def joint_index(self) -> np.ndarray:
        """``joints`` as an index array (n,) int64, made once (unpack runs per evaluation)."""
        return np.asarray(self.joints, dtype=np.int64)

    def unpack(self, vector: np.ndarray, base: BodyParams) -> BodyParams:
        """``base`` with the free parameters replaced from ``vector`` (N,)."""
        theta = np.array(base.theta, dtype=np.float64)
        theta[self.joint_index] = vector[: 3 * len(self.joints)].reshape(-1, 3)
        t = vector[self.t_slice] if self.translation else np.asarray(base.t, float)
        phi = np.array(base.phi, dtype=np.float64)
        phi[: self.n_shape] = vector[self.phi_slice]
        sigma = np.array(base.sigma, dtype=np.float64)
        sigma[: self.n_expr] = vector[self.sigma_slice]
        return BodyParams(theta=theta, t=np.array(t, dtype=np.float64), phi=phi, sigma=sigma)


def free_layout(
    model: BodyModel,
    groups: Sequence[str] = ("body",),
    translation: bool = True,
    shape: bool | int = False,
    expression: bool | int = False,
) -> ParamLayout:
    """A layout freeing the joints of the named ``model.joint_groups``; ``shape`` and
    ``expression`` free all components (True) or the first n (an int)."""
    joints: list[int] = []
    for g in groups:
        if g not in model.joint_groups:
            raise UsageError(f"model {model.name!r} has no joint group {g!r}")
        joints += [j for j in model.joint_groups[g] if j not in joints]
    n_s = model.n_shape if shape is True else int(shape)
    n_e = model.n_expr if expression is True else int(expression)
    return ParamLayout(tuple(joints), translation, min(n_s, model.n_shape), min(n_e, model.n_expr))


@dataclasses.dataclass(frozen=True)
class JacobianPlan:
    """Precomputed index work for one (point set, layout) pair; reuse it across calls.

    Only (point k, effective joint i) entries where some pair of k lies below i are
    computed ("links"); each link is written into its free joint's columns, and links of
    coupled joints are added through their 3x3 coupling matrices.
    """

    points: PointSet
    layout: ParamLayout
    eff: np.ndarray  # (n,) effective joints whose rotation the free joints drive
    link_eff: np.ndarray  # (L,) position in eff of each link
    link_sum: sp.csr_matrix  # (L, Q): the pairs below each link's joint
    link_sums: UnitRowSums  # link_sum's products
    link_B: np.ndarray  # (L,) sum of their weights
    dir_link: np.ndarray  # (Md,) links of the free joints themselves
    dir_k: np.ndarray  # (Md,) their point
    dir_f: np.ndarray  # (Md,) their free joint (column block)
    cpl_link: np.ndarray  # (Mc,) links of joints coupled to a free joint
    cpl_k: np.ndarray  # (Mc,)
    cpl_f: np.ndarray  # (Mc,)
    cpl_mat: np.ndarray  # (Mc, 3, 3) d theta_eff[coupled] / d theta[free]
    # The joints the points and Jacobian need (the bones' and eff's ancestors and
    # themselves); forward kinematics runs on them alone, indexed by their positions.
    need: np.ndarray  # (n_need,) joints, increasing
    need_parents: np.ndarray  # (n_need,) position in need of each one's parent, -1 for roots
    fk_rounds: tuple  # lbs.doubling_rounds(need_parents)
    bone_at: np.ndarray  # (Q,) position in need of each pair's bone
    eff_at: np.ndarray  # (n,) of eff
    eff_parent_at: np.ndarray  # (n,) of eff's parents, -1 for roots
    eff_has_root: bool  # whether eff_parent_at has a -1 (then G needs its identity row)
    link_joint_at: np.ndarray  # (L,) of each link's joint
    chain_at: np.ndarray  # (n_chain,) of points.chain
    chain_parent_at: np.ndarray  # (n_chain,) of its parents, -1 for roots
    dir_flat: np.ndarray  # (9 Md,) flat positions in the (K, 3, N) Jacobian of the dir links
    cpl_flat: np.ndarray  # (9 Mc,) the same for the coupled links

    @staticmethod
    def build(model: BodyModel, points: PointSet, layout: ParamLayout) -> JacobianPlan:
        free = list(layout.joints)
        couplings = [
            (free.index(int(s)), int(d), np.asarray(m))
            for d, s, m in zip(
                model.coupling_dst, model.coupling_src, model.coupling_matrix, strict=True
            )
            if s in free
        ]
        feeds = [(f, j, np.eye(3)) for f, j in enumerate(free)] + couplings
        eff = np.array(sorted({j for _, j, _ in feeds}), dtype=np.int64)
        pos = {int(j): i for i, j in enumerate(eff)}
        sub = model.subtree[np.ix_(eff, points.pair_bone)]  # (n, Q)
        i_idx, q_idx = np.nonzero(sub)
        k_idx = points.pair_kp[q_idx]
        link_key = k_idx * len(eff) + i_idx
        links, link_of = np.unique(link_key, return_inverse=True)
        n_l = len(links)
        link_sum = sp.csr_matrix(
            (np.ones(len(q_idx)), (link_of, q_idx)), shape=(n_l, len(points.pair_kp))
        )
        link_k, link_eff = links // max(len(eff), 1), links % max(len(eff), 1)
        parts: dict[str, list] = {
            "dl": [],
            "dk": [],
            "df": [],
            "cl": [],
            "ck": [],
            "cf": [],
            "cm": [],
        }
        for n, (f, j, mat) in enumerate(feeds):
            ls = np.flatnonzero(link_eff == pos[j])
            tag = "d" if n < len(free) else "c"
            parts[tag + "l"].append(ls)
            parts[tag + "k"].append(link_k[ls])
            parts[tag + "f"].append(np.full(len(ls), f))
            if tag == "c":
                parts["cm"].append(np.broadcast_to(mat, (len(ls), 3, 3)))

        def cat(key: str) -> np.ndarray:
            return (
                np.concatenate(parts[key]).astype(np.int64) if parts[key] else np.zeros(0, np.int64)
            )

        parents = np.asarray(model.parents, dtype=np.int64)
        need_mask = model.subtree[:, points.pair_bone].any(axis=1)
        if len(eff):
            need_mask |= model.subtree[:, eff].any(axis=1)
        need = np.flatnonzero(need_mask)
        at = np.full(model.n_joints + 1, -1, dtype=np.int64)  # at[-1] = -1 for "no parent"
        at[need] = np.arange(len(need))
        n_cols = layout.size
        dir_link, dir_k, dir_f = cat("dl"), cat("dk"), cat("df")
        cpl_link, cpl_k, cpl_f = cat("cl"), cat("ck"), cat("cf")

        def flat(k: np.ndarray, f: np.ndarray) -> np.ndarray:
            # Element [m, component, e] of the links' (M, 3, 3) block goes to
            # out[k_m, component, 3 f_m + e] of the C-ordered (K, 3, N) Jacobian.
            comp, e = np.arange(3)[None, :, None], np.arange(3)[None, None, :]
            pos = (k[:, None, None] * 3 + comp) * n_cols + 3 * f[:, None, None] + e
            return pos.reshape(-1)

        return JacobianPlan(
            points=points,
            layout=layout,
            eff=eff,
            link_eff=link_eff,
            link_sum=link_sum,
            link_sums=UnitRowSums.of(link_sum),
            link_B=np.asarray(link_sum @ points.pair_a),
            dir_link=dir_link,
            dir_k=dir_k,
            dir_f=dir_f,
            cpl_link=cpl_link,
            cpl_k=cpl_k,
            cpl_f=cpl_f,
            cpl_mat=np.concatenate(parts["cm"]) if parts["cm"] else np.zeros((0, 3, 3)),
            need=need,
            need_parents=at[parents[need]],
            fk_rounds=lbs.doubling_rounds(at[parents[need]]),
            bone_at=at[points.pair_bone],
            eff_at=at[eff],
            eff_parent_at=at[parents[eff]],
            eff_has_root=bool(np.any(at[parents[eff]] < 0)),
            link_joint_at=at[eff[link_eff]],
            chain_at=at[points.chain],
            chain_parent_at=at[parents[points.chain]],
            dir_flat=flat(dir_k, dir_f),
            cpl_flat=flat(cpl_k, cpl_f),
        )


@dataclasses.dataclass(frozen=True)
class RestPose:
    """What a point set's forward takes from phi and sigma alone (constant while only pose
    and translation are solved): rest joint heads ``heads`` (J, 3) and each pair's rest
    point relative to its bone's head, ``rel`` (Q, 3) = m_q - a_q h_bone, metres."""

    heads: np.ndarray
    rel: np.ndarray


def rest_pose(model: BodyModel, pts: PointSet, phi: np.ndarray, sigma: np.ndarray) -> RestPose:
    """The :class:`RestPose` of ``pts`` for shape ``phi`` (S,) and expression ``sigma`` (E,)."""
    heads = rest_joints(model, phi)
    m = pts.m0 + pts.dm_phi @ np.asarray(phi, float)
    if len(pts.expr_pairs) and np.any(sigma):
        m[pts.expr_pairs] += pts.dm_sigma @ np.asarray(sigma, float)
    return RestPose(heads, m - pts.pair_a[:, None] * heads[pts.pair_bone])


def _pairs(model: BodyModel, params: BodyParams, pts: PointSet, rest: RestPose | None = None):
    if rest is None:
        rest = rest_pose(model, pts, params.phi, params.sigma)
    heads = rest.heads
    theta_eff = effective_pose(model, params.theta)
    rot = lbs.rodrigues(theta_eff)
    G, w = lbs.forward_kinematics(rot, np.asarray(params.t, float), heads, model.parents)
    b = pts.pair_bone
    c = (G[b] @ rest.rel[:, :, None])[:, :, 0] + pts.pair_a[:, None] * w[b]
    return c, G, w, heads, theta_eff


def points_forward(model: BodyModel, params: BodyParams, points: PointSet) -> np.ndarray:
    """Posed points ``(K, 3)`` metres in the camera frame."""
    c = _pairs(model, params, points)[0]
    return points.gather_sums(c)


_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def points_and_jacobian(
    model: BodyModel, params: BodyParams, plan: JacobianPlan, rest: RestPose | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Posed points ``(K, 3)`` and ``d points / d free`` ``(K, 3, N)`` for ``plan.layout``;
    ``rest``: :func:`rest_pose` at ``params``' phi and sigma, when the caller keeps it."""
    pts, lay = plan.points, plan.layout
    if rest is None:
        rest = rest_pose(model, pts, params.phi, params.sigma)
    theta_eff = effective_pose(model, params.theta)
    # Forward kinematics on the joints needed only; G and w are indexed by plan.need.
    need = plan.need
    rot, jl = lbs.rotations_and_left_jacobians(theta_eff[need], plan.eff_at)
    G, w = lbs.forward_kinematics(
        rot, np.asarray(params.t, float), rest.heads[need], plan.need_parents, plan.fk_rounds
    )
    b = plan.bone_at
    c = (G[b] @ rest.rel[:, :, None])[:, :, 0] + pts.pair_a[:, None] * w[b]
    n_k = pts.n_points
    out = np.zeros((n_k, 3, lay.size))
    p = pts.gather_sums(c)
    n_f = len(lay.joints)
    G_pad = None
    if lay.n_shape or (n_f and plan.eff_has_root):
        G_pad = np.concatenate([G, np.eye(3)[None]])  # G_pad[-1]: the identity above roots
    if n_f:
        # Link (k, i): r = sum of the pairs of k below joint i, minus their weight times w_i.
        r = plan.link_sums(c) - plan.link_B[:, None] * w[plan.link_joint_at]
        g_parent = (G if G_pad is None else G_pad)[plan.eff_parent_at]
        omega = (g_parent @ jl)[plan.link_eff]  # (L, 3, e)
        # d p_k / d theta_i[e] = omega[:, e] x r, as (L, 3 components, 3 e): component a is
        # omega_{a+1} r_{a+2} - omega_{a+2} r_{a+1} (indices mod 3).
        d = omega[:, _NEXT] * r[:, _PREV, None] - omega[:, _PREV] * r[:, _NEXT, None]
        flat = out.reshape(-1)  # a view: out is new and C-ordered
        flat[plan.dir_flat] = d[plan.dir_link].reshape(-1)  # (k, f) unique per free joint
        if len(plan.cpl_link):
            np.add.at(flat, plan.cpl_flat, (d[plan.cpl_link] @ plan.cpl_mat).reshape(-1))
    if lay.translation:
        out[:, :, lay.t_slice] = pts.point_weight[:, None, None] * np.eye(3)[None]
    if lay.n_shape:
        s = lay.n_shape
        dm = (G[b] @ pts.dm_phi[:, :, :s]).reshape(len(b), -1)
        ch = pts.chain
        Y = (G_pad[plan.chain_parent_at] - G[plan.chain_at]) @ model.joints_shape_basis[ch, :, :s]
        d_phi = pts.gather_sums(dm) + pts.B @ Y.reshape(len(ch), -1)
        out[:, :, lay.phi_slice] = d_phi.reshape(n_k, 3, s)
    if lay.n_expr and len(pts.expr_pairs):
        e = lay.n_expr
        q = pts.expr_pairs
        dm = G[b[q]] @ pts.dm_sigma[:, :, :e]
        d_sig = pts.expr_gather_sums(dm.reshape(len(q), -1))
        out[:, :, lay.sigma_slice] = d_sig.reshape(n_k, 3, e)
    return p, out


def joint_point_set(
    model: BodyModel, joints: Sequence[int], offsets: np.ndarray | None = None
) -> PointSet:
    """One point per listed joint: its head plus a rest-pose ``offsets (K, 3)`` metres (model
    axes, default zero), carried rigidly by that joint's bone (e.g. to measure a bone's
    orientation by points along its axes)."""
    jidx = np.asarray(joints, dtype=np.int64)
    n = len(jidx)
    empty_i, empty_f = np.zeros(0, np.int64), np.zeros(0)
    pts = _build(
        model, [model.joint_names[j] for j in jidx], empty_i, empty_i, empty_f,
        np.arange(n), jidx, np.ones(n),
    )  # fmt: skip
    if offsets is None:
        return pts
    # One pair per point (weight 1 on its own bone), so the offset adds to that pair's m0.
    return dataclasses.replace(pts, m0=pts.m0 + np.asarray(offsets, float)[pts.pair_kp])
