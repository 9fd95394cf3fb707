"""The sequence objective over a window of frames, solved by a sparse Levenberg-Marquardt.

Unknowns: per frame the body joints' rotations (axis-angle) and the translation, x_f (P,).
Terms, all as least-squares residuals:

* ``keypoints`` per frame: the fit's body stage's data terms with its weights (body and
  foot 2D keypoints in reference pixels, confidence-weighted; the hands through their
  palms, 2D and POFs; the face's 2D keypoints), plain least squares as in the fit (an
  optional pseudo-Huber, ``robust_px``); ``pof``: the fit's body POF term; ``prior``: the
  fit's body pose prior. Without the temporal terms the window's minimum is the fit's.
* ``root`` per frame: the translation against the fit's, in centimetres: the fit's root
  keeps pulling, so the window cannot drift away with the flow; ``joints3d`` per frame:
  the body keypoints (camera coordinates, cm) against the fit's, the same anchor for the
  pose: what the detections and the flow do not move stays where the fit put it.
* ``tex`` per consecutive pair: the texture-consistency correspondences
  (:mod:`monocap.refine.pairs`) as displacements, ``pi(v_p(x_b)) - pi(v_p(x_a)) - d_p``,
  in reference pixels, averaged over the pair's vertices, pseudo-Huber. The vertices'
  projections are linearised at the fit (:func:`linearise_vertices`, once per frame): the
  window moves a pose by centimetres, and skinning 800 vertices with their Jacobian at
  every LM evaluation was two thirds of the solver's time.
* ``accel`` per interior frame: the manifold second difference of every body joint's
  rotation (:func:`monocap.refine.so3.accel`) and the second difference of the
  translation (cm); ``accel_points``: the second difference of the body keypoints
  relative to the hips' midpoint (cm), what the acceleration error measures; all scaled
  by (fps / 30)^2 so the weights mean the same at any frame rate.

The Jacobian is block-banded (a frame couples to its two neighbours on each side through
the acceleration), so the normal equations are solved in LAPACK's banded form
(``scipy.linalg.solveh_banded``); scipy's ``least_squares(method="lm")`` (MINPACK) takes
dense Jacobians only, which for a 40-frame window (2,880 unknowns) would cost seconds per
iteration. The robust terms follow IRLS: weights sqrt(rho') at the current point, cost
sum(rho), so the step uses the true gradient.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, solveh_banded

from monocap.body import BodyParams
from monocap.body.keypoints import JacobianPlan, ParamLayout, points_and_jacobian
from monocap.fit import projection, terms
from monocap.fit.model import KeypointModel
from monocap.fit.names import Term
from monocap.fit.objective import FrameProblem, StageObjective
from monocap.fit.solver import PALM_KEYPOINTS as _PALM_KP
from monocap.fit.solver import PALM_PARTS as _PALM_PARTS
from monocap.fit.upper_body import HIPS
from monocap.refine import so3
from monocap.refine.pairs import PairFlow

CM = 100.0  # metres -> centimetres: root and its acceleration
DATA_TERMS = frozenset({Term.body_2d, Term.L_foot_2d, Term.R_foot_2d, Term.body_pof})
# The body stages see the hands through their palms (monocap.fit.solver), as here.
PALM_KEYPOINTS = {"L_hand": _PALM_KP, "R_hand": _PALM_KP}
PALM_PARTS = {"L_hand": _PALM_PARTS, "R_hand": _PALM_PARTS}


@dataclass(frozen=True)
class WindowWeights:
    """Weights of the window objective (module docstring); squared-residual units."""

    # The data terms are the fit's own body stage, with its weights: the body and feet 2D
    # (per keypoint, reference px^2), the hands through their palms (2D and POFs), the
    # face's 2D keypoints, the body POFs and the pose prior. Re-solved without any temporal
    # term they give back the fit (validation: PA-MPJPE 64.8 against 64.9 mm), so whatever
    # refine changes is the smoothing's doing; the last session's reduced POF and prior
    # weights, robust 2D loss and missing hand and face terms cost 2.5 mm PA-MPJPE even
    # without smoothing (docs/refine.md, third round).
    keypoints: float = 1.0
    keypoints_hand: float = 1.0
    keypoints_face: float = 1.0
    pof: float = 22500.0
    pof_hand: float = 2500.0
    prior: float = 200.0
    # pseudo-Huber scale of the 2D terms, reference px; 0: plain least squares, the fit's
    robust_px: float = 0.0
    root: float = 0.05  # per cm^2 of translation from the fit's
    joints3d: float = 0.0  # per cm^2 of each body keypoint from the fit's (camera frame)
    tex: float = 18.0  # the mean over a pair's vertices counts like this many keypoints
    tex_robust_px: float = 3.0
    accel_rot: float = 6.0e4  # per rad^2 of second difference at 30 fps
    accel_root: float = 90.0  # per cm^2 of second difference at 30 fps
    # per cm^2 of second difference of each body keypoint relative to the hips' midpoint at
    # 30 fps: what the acceleration error measures. A rotation's acceleration weighs every
    # joint alike, so it smoothed the limbs' real swings as hard as the spine's jitter.
    accel_points: float = 100.0
    # pseudo-Huber scale of each keypoint's second difference, cm at 30 fps; 0: plain
    accel_points_robust_cm: float = 0.0
    max_iter: int = 12
    # stop when a step gains at most this fraction of the cost: at 1e-4 the last half of
    # the steps each gained under 1 % (cam03: 9-11 steps a window, 5-6 at 1e-2), and
    # validation moved by at most 0.1 mm MPJPE / PA-MPJPE (docs/refine.md, fourth round)
    ftol: float = 1e-2


@dataclass(frozen=True)
class WindowResult:
    """Solved ``params`` per frame, final ``cost``, LM ``iterations``, accepted steps."""

    params: list[BodyParams]
    cost: float
    iterations: int
    accepted: int


def _robust(r: np.ndarray, jac: np.ndarray, delta: float | np.ndarray, dim: int = 2):
    """IRLS pseudo-Huber on ``dim``-vectors: scaled (r, J) and the rho cost sum;
    ``delta``: the scale, one or one per vector."""
    if r.size == 0 or np.all(np.asarray(delta) <= 0):  # a term of weight 0: rows are zero
        return r, jac, float(r @ r)
    e = r.reshape(-1, dim)
    s2 = np.einsum("kd,kd->k", e, e) / delta**2
    root = np.sqrt(1.0 + s2)
    rho = 2.0 * delta**2 * (root - 1.0)
    w = np.repeat(1.0 / np.sqrt(root), dim)  # sqrt(rho'), rho'(s2) = 1 / sqrt(1 + s2)
    return r * w, jac * w[:, None], float(rho.sum())


class Blocks:
    """The normal equations H dx = -g of F frames of P unknowns, in banded blocks.

    ``h[f, k]`` is H's block (f, f + k), k = 0, 1, 2; ``g (F, P)``; ``cost`` 0.5 sum r^2
    (rho for robust terms).
    """

    def __init__(self, n_frames: int, p: int) -> None:
        self.h = np.zeros((n_frames, 3, p, p))
        self.g = np.zeros((n_frames, p))
        self.cost = 0.0
        self.p = p

    def add(self, frames: tuple[int, ...], r: np.ndarray, jacs: list[np.ndarray], cost=None):
        """Rows ``r (M,)`` with Jacobians ``jacs[i] (M, P)`` wrt frame ``frames[i]``
        (increasing, at most two apart)."""
        if r.size == 0:
            return
        self.cost += 0.5 * (float(r @ r) if cost is None else cost)
        for i, fi in enumerate(frames):
            self.g[fi] += jacs[i].T @ r
            for k in range(i, len(frames)):
                self.h[fi, frames[k] - fi] += jacs[i].T @ jacs[k]

    def solve(self, lam: float) -> np.ndarray:
        """Step ``dx (F, P)`` of (H + lam diag(H)) dx = -g (Marquardt's scaling)."""
        n_f, _, p, _ = self.h.shape
        n = n_f * p
        u = 3 * p - 1
        ab = np.zeros((u + 1, n))
        r, c = np.meshgrid(np.arange(p), np.arange(p), indexing="ij")
        for k in range(3):
            keep = (r <= c) if k == 0 else np.ones_like(r, bool)
            rows = (u - k * p + r - c)[keep]
            for f in range(n_f - k):
                cols = ((f + k) * p + c)[keep]
                ab[rows, cols] = self.h[f, k][keep]
        diag = ab[u].copy()
        ab[u] += lam * np.maximum(diag, 1e-6) + 1e-9
        return -solveh_banded(ab, self.g.reshape(-1), check_finite=False).reshape(n_f, p)


def _hip_relative(body: np.ndarray, d_body: np.ndarray):
    """Body keypoints relative to the hips' midpoint, flat ``(3B,)`` m, and their Jacobian
    ``(3B, P)``, from the body keypoints ``body (B, 3)`` and ``d_body (B, 3, P)``."""
    hips = list(HIPS)
    rel = body - body[hips].mean(axis=0)
    d_rel = d_body - d_body[hips].mean(axis=0)
    return rel.reshape(-1), d_rel.reshape(-1, d_body.shape[-1])


@dataclass(frozen=True)
class VertexLinearisation:
    """Projections ``uv (N, 2)`` px of the tracked vertices at ``x0 (P,)`` and ``d_uv
    (N, 2, P)``: uv(x) ~ uv + d_uv (x - x0)."""

    uv: np.ndarray
    d_uv: np.ndarray
    x0: np.ndarray

    def at(self, x: np.ndarray) -> np.ndarray:
        return self.uv + self.d_uv @ (x - self.x0)


def linearise_vertices(
    kmodel: KeypointModel,
    layout: ParamLayout,
    plan: JacobianPlan,
    params: BodyParams,
    intrinsics: tuple[float, float, float, float],
) -> VertexLinearisation:
    """:class:`VertexLinearisation` of ``plan``'s vertices at ``params``."""
    pts, d_pts = points_and_jacobian(kmodel.model, params, plan)
    proj = projection.perspective(pts, *intrinsics)
    d_uv = np.einsum("kab,kbn->kan", proj.d_points, d_pts)
    return VertexLinearisation(proj.uv, d_uv, layout.pack(params))


@dataclass(frozen=True)
class _TexTerm:
    """One pair's ``tex`` residual before the robust loss, affine in the unknowns:
    ``r0 (2n,) + jb (2n, P) x_b - ja_neg (2n, P) x_a``, robust scale ``delta``."""

    r0: np.ndarray
    ja_neg: np.ndarray
    jb: np.ndarray
    delta: float


@dataclass(frozen=True)
class WindowProblem:
    """What stays fixed while a window is solved.

    ``base`` per frame the parameters the unknowns replace parts of (the fit's, with the
    smoothed fingers and expression); ``problems`` the fit's frame problems; ``pairs[f]``
    the correspondences from frame f to f+1 (None: no pair term); ``joined (F-1,) bool``
    whether frames f and f+1 are one shot (acceleration terms only within shots);
    ``solve (F,) bool`` frames whose unknowns are free (the others keep ``base``);
    ``vertices[f]`` frame f's :class:`VertexLinearisation` (None without a pair);
    ``anchors[f] (B, 3)`` metres the body keypoints of the fit (None: no ``joints3d`` term).
    """

    base: list[BodyParams]
    problems: list[FrameProblem]
    pairs: list[PairFlow | None]
    vertices: list[VertexLinearisation | None]
    joined: np.ndarray
    solve: np.ndarray
    fps: float
    anchors: list[np.ndarray | None] | None = None


class WindowSolver:
    """Evaluates and solves :class:`WindowProblem` for one body model and vertex set."""

    def __init__(
        self,
        kmodel: KeypointModel,
        layout: ParamLayout,
        weights: WindowWeights,
    ) -> None:
        self.kmodel = kmodel
        self.layout = layout
        self.w = weights
        self.rot_joints = np.asarray(layout.joints, np.int64)
        include = set(DATA_TERMS)
        for side in ("L", "R"):
            if weights.keypoints_hand > 0:
                include.add(Term(f"{side}_hand_2d"))
            if weights.pof_hand > 0:
                include.add(Term(f"{side}_hand_pof"))
        if weights.keypoints_face > 0:
            include.add(Term.face_2d)
        self.include = frozenset(include)
        body = kmodel.slices["body"]
        self.body_rows = tuple(range(body.start, body.stop))
        self._tex_cache: tuple[WindowProblem, dict[int, _TexTerm]] | None = None
        # Per frame of the window being solved: its data terms' objective (built once) and
        # where the body keypoints are among the rows it evaluates.
        self._objectives: (
            tuple[WindowProblem, dict[int, tuple[StageObjective, np.ndarray]]] | None
        ) = None

    def _objective(self, wp: WindowProblem, f: int) -> tuple[StageObjective, np.ndarray]:
        """Frame ``f``'s data terms as the fit's stage objective (its constant work done
        once a window; the generic terms cost twice as much an evaluation), and the body
        keypoints' positions in its evaluated rows."""
        if self._objectives is None or self._objectives[0] is not wp:
            self._objectives = (wp, {})
        cache = self._objectives[1]
        if f not in cache:
            obj = StageObjective(
                self._frame_problem(wp.problems[f]),
                self.kmodel,
                self.layout,
                PALM_KEYPOINTS,
                PALM_PARTS,
                include=self.include,
                extra_rows=self.body_rows,
            )
            cache[f] = (obj, obj.local_rows(self.body_rows))
        return cache[f]

    def _frame_problem(self, problem: FrameProblem) -> FrameProblem:
        w = self.w
        weights = terms.Weights(
            keypoints_body=w.keypoints,
            keypoints_foot=w.keypoints,
            keypoints_hand=w.keypoints_hand,
            keypoints_face=w.keypoints_face,
            pof_body=w.pof,
            pof_hand=w.pof_hand,
            prior_body=w.prior,
            prior_hand=0.0,
        )
        return dataclasses.replace(problem, weights=weights)

    def evaluate(self, wp: WindowProblem, x: np.ndarray) -> Blocks:
        """Cost and normal equations at ``x (F, P)``."""
        lay, w = self.layout, self.w
        n_f, p = x.shape
        blocks = Blocks(n_f, p)
        params = [lay.unpack(x[f], wp.base[f]) for f in range(n_f)]
        relative: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n_f
        for f in range(n_f):
            if not wp.solve[f]:
                continue
            obj, body = self._objective(wp, f)
            r, jac, pts, dpts = obj.evaluate(params[f])
            if w.accel_points > 0:
                relative[f] = _hip_relative(pts[body], dpts[body])
            rs, jacs = [r], [jac]
            m = 2 * obj.n_2d  # the 2D pairs' rows come first
            if w.robust_px > 0 and m:
                # Each 2D pair's scale grows with the root of its group's weight.
                scale = w.robust_px * np.sqrt(obj.weight_2d)
                r2, j2, rho = _robust(r[:m], jac[:m], scale)
                rs, jacs = [r2, r[m:]], [j2, jac[m:]]
                cost = rho + float(r[m:] @ r[m:])
            else:
                cost = float(r @ r)
            sw = np.sqrt(w.root) * CM
            jac = np.zeros((3, p))
            jac[:, lay.t_slice] = sw * np.eye(3)
            rs.append(sw * (params[f].t - wp.base[f].t))
            jacs.append(jac)
            cost += float(rs[-1] @ rs[-1])
            anchor = None if wp.anchors is None else wp.anchors[f]
            if w.joints3d > 0 and anchor is not None:
                sj = np.sqrt(w.joints3d) * CM
                rs.append((sj * (pts[body] - anchor)).reshape(-1))
                jacs.append(sj * dpts[body].reshape(-1, p))
                cost += float(rs[-1] @ rs[-1])
            blocks.add((f,), np.concatenate(rs), [np.concatenate(jacs)], cost)
        for f, tex in self._tex_terms(wp).items():
            r = (tex.r0 + tex.jb @ x[f + 1] - tex.ja_neg @ x[f]).reshape(-1)
            jab = np.concatenate([-tex.ja_neg, tex.jb], 1)
            r, jab, rho = _robust(r, jab, tex.delta)
            ja, jb = jab[:, :p] * wp.solve[f], jab[:, p:] * wp.solve[f + 1]
            blocks.add((f, f + 1), r, [ja, jb], rho)
        self._accel(wp, params, blocks)
        if w.accel_points > 0:
            self._accel_points(wp, relative, blocks)
        return blocks

    def _tex_terms(self, wp: WindowProblem) -> dict[int, _TexTerm]:
        """The ``tex`` term's linear pieces per pair (the vertices are linearised, so its
        residual is affine in the two frames' unknowns), built once per problem: looking up
        800 vertices' projections twice per pair and evaluation was a quarter of it."""
        if self._tex_cache is not None and self._tex_cache[0] is wp:
            return self._tex_cache[1]
        w, out = self.w, {}
        for f, pair in enumerate(wp.pairs):
            if w.tex <= 0 or pair is None or not len(pair.ids):
                continue
            if not (wp.solve[f] or wp.solve[f + 1]):
                continue
            lin_a, lin_b = wp.vertices[f], wp.vertices[f + 1]
            if lin_a is None or lin_b is None:
                continue
            ids = pair.ids
            scale = terms.REF_BOX_PX / wp.problems[f + 1].box_px
            s = np.sqrt(w.tex / len(ids)) * scale
            p = lin_a.d_uv.shape[-1]
            ja = s * lin_a.d_uv[ids].reshape(-1, p)
            jb = s * lin_b.d_uv[ids].reshape(-1, p)
            # r(x_a, x_b) = s (uv_b(x_b) - uv_a(x_a) - disp), uv(x) = uv + d_uv (x - x0)
            r0 = (s * (lin_b.uv[ids] - lin_a.uv[ids] - pair.disp)).reshape(-1)
            r0 = r0 - jb @ lin_b.x0 + ja @ lin_a.x0
            out[f] = _TexTerm(r0, ja, jb, w.tex_robust_px * s)
        self._tex_cache = (wp, out)
        return out

    def _accel_points(self, wp: WindowProblem, relative: list, blocks: Blocks) -> None:
        """The ``accel_points`` term: second differences of the hip-relative body keypoints
        (cm), times (fps / 30)^2, over frames joined in one shot."""
        sp = np.sqrt(self.w.accel_points) * CM * (wp.fps / 30.0) ** 2
        delta = np.sqrt(self.w.accel_points) * self.w.accel_points_robust_cm  # 0: plain
        for m in range(1, len(relative) - 1):
            trio = relative[m - 1 : m + 2]
            if not (wp.joined[m - 1] and wp.joined[m]) or any(q is None for q in trio):
                continue
            r = sp * (trio[0][0] - 2.0 * trio[1][0] + trio[2][0])
            coef = (1.0, -2.0, 1.0)
            jac = np.concatenate([sp * c * q[1] for c, q in zip(coef, trio, strict=True)], 1)
            r, jac, rho = _robust(r, jac, delta, dim=3)
            blocks.add((m - 1, m, m + 1), r, np.split(jac, 3, axis=1), rho)

    def _accel(self, wp: WindowProblem, params: list[BodyParams], blocks: Blocks) -> None:
        """The ``accel`` term at every interior frame joined to both neighbours. Its
        Jacobian is block-diagonal (one 3x3 block per joint, the identity on the
        translation), so the normal equations' blocks are built from the 3x3 blocks
        directly, all frames at once: dense products of 72 columns per frame were most
        of the term's time."""
        n_f = len(params)
        if n_f < 3:
            return
        lay, w = self.layout, self.w
        time_scale = (wp.fps / 30.0) ** 2
        theta = np.stack([np.asarray(q.theta, float)[self.rot_joints] for q in params])
        a, d_prev, d_mid, d_next = so3.accel(theta)
        t = np.stack([q.t for q in params])
        n_j = len(self.rot_joints)
        sr = np.sqrt(w.accel_rot) * time_scale
        st = np.sqrt(w.accel_root) * CM * time_scale
        solve = np.asarray(wp.solve, bool)
        mids = np.array(
            [
                m
                for m in range(1, n_f - 1)
                if wp.joined[m - 1] and wp.joined[m] and solve[m - 1 : m + 2].any()
            ],
            np.int64,
        )
        if not len(mids):
            return
        r_rot = sr * a[mids - 1]  # (M, J, 3)
        r_t = st * (t[mids - 1] - 2.0 * t[mids] + t[mids + 1])  # (M, 3)
        blocks.cost += 0.5 * float((r_rot**2).sum() + (r_t**2).sum())
        # per neighbour k (previous, middle, next): the 3x3 blocks, zero where k is fixed
        on = np.stack([solve[mids - 1 + k] for k in range(3)]).astype(float)  # (3, M)
        d = [
            sr * dk[mids - 1] * on[k][:, None, None, None]
            for k, dk in enumerate((d_prev, d_mid, d_next))
        ]
        coef = [st * c * on[k][:, None] for k, c in enumerate((1.0, -2.0, 1.0))]  # (M, 1)
        rot = 3 * np.arange(n_j)[:, None, None] + np.zeros((1, 3, 3), np.int64)
        rows, cols = rot + np.arange(3)[None, :, None], rot + np.arange(3)[None, None, :]
        ts = lay.t_slice
        for i in range(3):
            fi = mids - 1 + i
            g = blocks.g[fi]  # a copy (fancy index): written back below
            g[:, : 3 * n_j] += np.einsum("mjab,mja->mjb", d[i], r_rot).reshape(len(mids), -1)
            g[:, ts] += coef[i] * r_t
            blocks.g[fi] = g
            for k in range(i, 3):
                blk = np.einsum("mjab,mjac->mjbc", d[i], d[k])  # (M, J, 3, 3)
                blocks.h[fi[:, None, None, None], k - i, rows[None], cols[None]] += blk
                tt = (coef[i] * coef[k])[:, :, None] * np.eye(3)[None]
                blocks.h[fi[:, None, None], k - i, ts.start + np.arange(3)[None, :, None],
                         ts.start + np.arange(3)[None, None, :]] += tt  # fmt: skip

    def solve(self, wp: WindowProblem, x0: np.ndarray | None = None) -> WindowResult:
        """Levenberg-Marquardt from ``x0 (F, P)`` (default: ``base``)."""
        lay = self.layout
        x = np.stack([lay.pack(b) for b in wp.base]) if x0 is None else np.array(x0, float)
        free = np.asarray(wp.solve, bool)
        if not free.any():
            return WindowResult(list(wp.base), 0.0, 0, 0)
        cur = self.evaluate(wp, x)
        lam, accepted, it = 1e-3, 0, 0
        while it < self.w.max_iter:
            it += 1
            try:
                dx = cur.solve(lam)
            except LinAlgError:
                lam *= 10.0
                continue
            dx[~free] = 0.0
            trial = x + dx
            new = self.evaluate(wp, trial)
            if new.cost < cur.cost:
                gain = cur.cost - new.cost
                x, cur, accepted = trial, new, accepted + 1
                lam = max(lam / 3.0, 1e-7)
                if gain <= self.w.ftol * max(cur.cost, 1e-12):
                    break
            else:
                lam *= 4.0
                if lam > 1e6:
                    break
        params = [lay.unpack(x[f], wp.base[f]) for f in range(len(wp.base))]
        # The tex pieces and objectives are this window's alone; dropping them keeps one
        # window in memory.
        self._tex_cache = None
        self._objectives = None
        return WindowResult(params, float(cur.cost), it, accepted)
