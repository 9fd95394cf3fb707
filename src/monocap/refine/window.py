"""The sequence objective over a window of frames, solved by a sparse Levenberg-Marquardt.

Unknowns: per frame the body joints' rotations (axis-angle) and the translation, x_f (P,).
Terms, all as least-squares residuals:

* ``keypoints`` per frame: the fit's body and foot 2D keypoint terms (reference pixels,
  confidence-weighted) under a pseudo-Huber loss, so a detector's outlier pulls with a
  bounded force; ``pof``: the fit's body POF term; ``prior``: the fit's body pose prior.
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
  translation (cm), scaled by (fps / 30)^2 so the weights mean the same at any frame rate.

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
from monocap.fit.objective import FrameProblem, frame_residuals
from monocap.refine import so3
from monocap.refine.pairs import PairFlow

CM = 100.0  # metres -> centimetres: root and its acceleration
DATA_TERMS = frozenset({Term.body_2d, Term.L_foot_2d, Term.R_foot_2d, Term.body_pof})


@dataclass(frozen=True)
class WindowWeights:
    """Weights of the window objective (module docstring); squared-residual units."""

    keypoints: float = 1.0  # body and feet 2D, per keypoint (reference px^2), as the fit
    robust_px: float = 8.0  # pseudo-Huber scale of the 2D terms, reference px
    # A third of the fit's POF weight, half its prior's: on the validation sequences the
    # fit's own 22500 gave 1.8 mm better PA-MPJPE but 10 % more 2D distance, and on the
    # evidence sequence (tests/refine, 5-degree POF noise) 5 mm worse MPJPE than the fit.
    pof: float = 7500.0
    prior: float = 100.0
    root: float = 0.05  # per cm^2 of translation from the fit's
    joints3d: float = 0.0  # per cm^2 of each body keypoint from the fit's (camera frame)
    tex: float = 18.0  # the mean over a pair's vertices counts like this many keypoints
    tex_robust_px: float = 3.0
    accel_rot: float = 6.0e5  # per rad^2 of second difference at 30 fps
    accel_root: float = 90.0  # per cm^2 of second difference at 30 fps
    max_iter: int = 12
    ftol: float = 1e-4


@dataclass(frozen=True)
class WindowResult:
    """Solved ``params`` per frame, final ``cost``, LM ``iterations``, accepted steps."""

    params: list[BodyParams]
    cost: float
    iterations: int
    accepted: int


def _robust(r: np.ndarray, jac: np.ndarray, delta: float, dim: int = 2):
    """IRLS pseudo-Huber on ``dim``-vectors: scaled (r, J) and the rho cost sum."""
    if r.size == 0:
        return r, jac, 0.0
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

    def _frame_problem(self, problem: FrameProblem) -> FrameProblem:
        w = self.w
        weights = terms.Weights(
            keypoints_body=w.keypoints,
            keypoints_foot=w.keypoints,
            pof_body=w.pof,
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
        for f in range(n_f):
            if not wp.solve[f]:
                continue
            prob = self._frame_problem(wp.problems[f])
            mk = self.kmodel.evaluate(params[f], lay)
            for res in frame_residuals(prob, mk, lay, params[f], include=DATA_TERMS):
                if res.name.endswith("_2d"):
                    r, jac, rho = _robust(res.r, res.jac, w.robust_px * np.sqrt(w.keypoints))
                    blocks.add((f,), r, [jac], rho)
                else:
                    blocks.add((f,), res.r, [res.jac])
            sw = np.sqrt(w.root) * CM
            jac = np.zeros((3, p))
            jac[:, lay.t_slice] = sw * np.eye(3)
            blocks.add((f,), sw * (params[f].t - wp.base[f].t), [jac])
            anchor = None if wp.anchors is None else wp.anchors[f]
            if w.joints3d > 0 and anchor is not None:
                rows = mk.slices["body"]
                sj = np.sqrt(w.joints3d) * CM
                r = (sj * (mk.points[rows] - anchor)).reshape(-1)
                blocks.add((f,), r, [sj * mk.d_points[rows].reshape(-1, p)])
        for f, pair in enumerate(wp.pairs):
            if w.tex <= 0 or pair is None or not len(pair.ids):
                continue
            if not (wp.solve[f] or wp.solve[f + 1]):
                continue
            lin_a, lin_b = wp.vertices[f], wp.vertices[f + 1]
            if lin_a is None or lin_b is None:
                continue
            uv_a, d_a = lin_a.at(x[f]), lin_a.d_uv
            uv_b, d_b = lin_b.at(x[f + 1]), lin_b.d_uv
            ids = pair.ids
            scale = terms.REF_BOX_PX / wp.problems[f + 1].box_px
            s = np.sqrt(w.tex / len(ids)) * scale
            r = (s * (uv_b[ids] - uv_a[ids] - pair.disp)).reshape(-1)
            jab = np.concatenate([-s * d_a[ids].reshape(-1, p), s * d_b[ids].reshape(-1, p)], 1)
            r, jab, rho = _robust(r, jab, w.tex_robust_px * s)
            ja, jb = jab[:, :p] * wp.solve[f], jab[:, p:] * wp.solve[f + 1]
            blocks.add((f, f + 1), r, [ja, jb], rho)
        self._accel(wp, params, blocks)
        return blocks

    def _accel(self, wp: WindowProblem, params: list[BodyParams], blocks: Blocks) -> None:
        n_f = len(params)
        if n_f < 3:
            return
        lay, w, p = self.layout, self.w, blocks.p
        time_scale = (wp.fps / 30.0) ** 2
        theta = np.stack([np.asarray(q.theta, float)[self.rot_joints] for q in params])
        a, d_prev, d_mid, d_next = so3.accel(theta)
        t = np.stack([q.t for q in params])
        n_j = len(self.rot_joints)
        sr = np.sqrt(w.accel_rot) * time_scale
        st = np.sqrt(w.accel_root) * CM * time_scale
        for m in range(1, n_f - 1):
            if not (wp.joined[m - 1] and wp.joined[m]):
                continue
            if not wp.solve[m - 1 : m + 2].any():
                continue
            r = np.concatenate([sr * a[m - 1].reshape(-1), st * (t[m - 1] - 2 * t[m] + t[m + 1])])
            jacs = []
            for k, d in enumerate((d_prev, d_mid, d_next)):
                jac = np.zeros((3 * n_j + 3, p))
                for j in range(n_j):
                    jac[3 * j : 3 * j + 3, 3 * j : 3 * j + 3] = sr * d[m - 1, j]
                jac[3 * n_j :, lay.t_slice] = st * (-2.0 if k == 1 else 1.0) * np.eye(3)
                jacs.append(jac * wp.solve[m - 1 + k])
            blocks.add((m - 1, m, m + 1), r, jacs)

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
        return WindowResult(params, float(cur.cost), it, accepted)
