"""The full objective F = F^B + F^LH + F^RH + F^T + F^F + R^phi + R^sigma for one frame.

:func:`frame_residuals` evaluates every named term (see :mod:`monocap.fit.terms`) for the
current parameters, with Jacobians wrt the free parameters of a ``ParamLayout``.
Term names: :class:`monocap.fit.names.Term` (``<group>_2d`` for each keypoint group,
``<group>_pof`` for the POF groups, ``<group>_prior`` for each pose-prior block of the body
model, ``body_learned_prior`` for the learned mixture (when the problem carries one),
``shape`` (R^phi) and ``expression`` (R^sigma)).
"""

from __future__ import annotations

import functools
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from monocap.body.keypoints import ParamLayout
from monocap.body.mixture import PoseMixture, mixture_jacobian, mixture_values
from monocap.body.model import BodyParams, PriorBlock
from monocap.fit import names, projection, terms
from monocap.fit.measurements import PART_GROUPS, Measurements, box_size, drop_outside_image
from monocap.fit.names import Term
from monocap.fit.upper_body import assume_vertical_legs, is_upper_body_only
from monocap.skeleton import Group


@dataclass(frozen=True)
class ModelKeypoints:
    """Model keypoints and their Jacobian wrt one parameter layout's free vector.

    ``points`` (K, 3) metres, camera coordinates, all groups stacked; ``slices`` maps each
    keypoint group to its rows; ``d_points`` (K, 3, N) d points / d x for the layout
    (:class:`monocap.body.keypoints.ParamLayout`: theta of the free joints, t, phi, sigma).
    ``slices_2d``: the rows the 2D terms compare with each group's detections (the
    detector's own keypoints, :mod:`monocap.fit.detector_points`); None: ``slices``.
    """

    points: np.ndarray
    slices: Mapping[str, slice]
    d_points: np.ndarray
    slices_2d: Mapping[str, slice] | None = None

    @property
    def rows_2d(self) -> Mapping[str, slice]:
        return self.slices if self.slices_2d is None else self.slices_2d

    def compared(self, n_points: int) -> np.ndarray:
        """The first ``n_points`` keypoints (the model's, ``slices`` layout) ``(K, 3)``, each
        group's rows replaced by the points its 2D term compares (``rows_2d``)."""
        out = np.array(self.points[:n_points])
        for group, rows in self.rows_2d.items():
            own = self.slices[group]
            if rows != own:
                out[own] = self.points[rows]
        return out


def theta_selection(layout: ParamLayout, joints: np.ndarray) -> np.ndarray:
    """d theta[joints].ravel() / d x: (3n, N) zeros and ones for ``layout`` (read-only)."""
    return _theta_selection(layout, tuple(int(j) for j in joints))


@functools.lru_cache(maxsize=256)
def _theta_selection(layout: ParamLayout, joints: tuple[int, ...]) -> np.ndarray:
    # Cached: the same (layout, prior block) pair recurs at every LM step of a stage.
    pos = {int(j): i for i, j in enumerate(layout.joints)}
    out = np.zeros((3 * len(joints), layout.size))
    for row, j in enumerate(joints):
        if j in pos:
            out[3 * row : 3 * row + 3, 3 * pos[j] : 3 * pos[j] + 3] = np.eye(3)
    out.flags.writeable = False
    return out


def block_selection(layout: ParamLayout, block: str, size: int) -> np.ndarray:
    """d phi / d x (``block`` "phi") or d sigma / d x ("sigma"): (size, N)."""
    out = np.zeros((size, layout.size))
    sl = layout.phi_slice if block == "phi" else layout.sigma_slice
    n_free = sl.stop - sl.start
    out[:n_free, sl] = np.eye(n_free)
    return out


def zref_row(layout: ParamLayout) -> np.ndarray:
    """d t_z / d x: (N,), the weak-perspective reference depth's derivative."""
    out = np.zeros(layout.size)
    if layout.translation:
        out[layout.t_slice.start + 2] = 1.0
    return out


@dataclass(frozen=True)
class FrameProblem:
    """Everything about one frame that stays fixed while its parameters are solved."""

    meas: Measurements
    intrinsics: tuple[float, float, float, float]
    box_px: float
    projection: str = projection.PERSPECTIVE
    weights: terms.Weights = field(default_factory=terms.Weights)
    priors: Mapping[str, PriorBlock] = field(default_factory=dict)
    upper_body: bool = False
    # The learned pose prior (monocap.fit.pose_prior) and its joints, when in use.
    mixture: PoseMixture | None = None
    mixture_joints: tuple[int, ...] = ()
    # The centre of R^phi (S,) (monocap.fit.stature.shape_centre); None: phi = 0.
    shape_mean: np.ndarray | None = None


def _weight_2d(group: str, w: terms.Weights) -> float:
    g = Group.parse(group)
    if g is Group.body:
        return w.keypoints_body
    if g.is_hand:
        return w.keypoints_hand
    if g.is_foot:
        return w.keypoints_foot
    return w.keypoints_face


def frame_residuals(
    problem: FrameProblem,
    mk: ModelKeypoints,
    layout: ParamLayout,
    params: BodyParams,
    keypoint_masks: Mapping[str, np.ndarray] | None = None,
    part_masks: Mapping[str, np.ndarray] | None = None,
    include: Collection[str] | None = None,
) -> list[terms.Residual]:
    """Every term of the objective at the current parameters (module docstring for names).

    ``keypoint_masks`` / ``part_masks``: per group, optional boolean masks (K,) / (P,)
    restricting its 2D / POF terms (the torso stage uses only the torso's keypoints and
    parts; the body stages see the hands through their palms). ``include``: only
    these 2D, POF and regulariser terms, plus the priors over any of ``layout``'s free
    joints; the terms left out must not depend on the free parameters (a stage that frees
    only one hand's fingers needs only that hand's terms: the others are constants).
    """

    if include is not None:
        include = frozenset(names.terms(include))

    def want(name: Term) -> bool:
        return include is None or name in include

    w = problem.weights
    d_points = mk.d_points
    d_zref = zref_row(layout)
    proj = projection.project(mk.points, problem.projection, problem.intrinsics, float(params.t[2]))
    out: list[terms.Residual] = []
    for group, kp in problem.meas.keypoints.items():
        rows = mk.rows_2d.get(group)
        if rows is None or not want(Term.keypoints_2d(group)):
            continue
        conf = kp.conf
        if keypoint_masks is not None and group in keypoint_masks:
            conf = np.where(keypoint_masks[group], conf, 0.0)
        sub = projection.Projection(proj.uv[rows], proj.d_points[rows], proj.d_zref[rows])
        out.append(
            terms.keypoints_2d(
                Term.keypoints_2d(group),
                sub,
                d_points[rows],
                d_zref,
                kp.uv,
                conf,
                problem.box_px,
                _weight_2d(group, w),
            )
        )
    for group, parts in PART_GROUPS.items():
        rows = mk.slices.get(group)
        if rows is None or not want(Term.pof(group)):
            continue
        po = problem.meas.pofs.get(group)
        if po is None:
            continue
        dirs, conf = po.dirs, po.conf
        weight = w.pof_body if group is Group.body else w.pof_hand
        if part_masks is not None and group in part_masks:
            conf = np.where(part_masks[group], conf, 0.0)
        out.append(
            terms.pof(Term.pof(group), mk.points[rows], d_points[rows], parts, dirs, conf, weight)
        )
    free = set(layout.joints)
    for name, prior in problem.priors.items():
        if include is not None and not free.intersection(int(j) for j in prior.joints):
            continue
        weight = w.prior_hand if Group.parse(name).is_hand else w.prior_body
        x = np.asarray(params.theta, float)[prior.joints].reshape(-1)
        out.append(
            terms.gaussian_prior(
                Term.prior(name),
                x,
                theta_selection(layout, prior.joints),
                prior.mu,
                prior.A,
                weight,
            )
        )
    mix_free = include is None or free.intersection(problem.mixture_joints)
    if problem.mixture is not None and mix_free:
        joints = np.asarray(problem.mixture_joints)
        out.append(
            terms.mixture_prior(
                Term.body_learned_prior,
                problem.mixture,
                np.asarray(params.theta, float)[joints].reshape(-1),
                theta_selection(layout, joints),
                w.prior_learned,
            )
        )
    phi, sigma = np.asarray(params.phi, float), np.asarray(params.sigma, float)
    if want(Term.shape):
        centre = 0.0 if problem.shape_mean is None else problem.shape_mean
        d_phi = block_selection(layout, "phi", len(phi))
        out.append(terms.l2(Term.shape, phi - centre, d_phi, w.shape))
    if want(Term.expression):
        out.append(
            terms.l2(
                Term.expression, sigma, block_selection(layout, "sigma", len(sigma)), w.expression
            )
        )
    return out


def reprojection_errors(
    problem: FrameProblem, mk: ModelKeypoints, t: np.ndarray
) -> dict[str, float]:
    """Per keypoint group, the confidence-weighted mean 2D distance in pixels between the
    detected and the projected keypoints (NaN when the group has no detection)."""
    proj = projection.project(mk.points, problem.projection, problem.intrinsics, float(t[2]))
    out = {}
    for group, kp in problem.meas.keypoints.items():
        rows = mk.rows_2d.get(group)
        c = terms.valid_weights(kp.conf, kp.uv)
        if rows is None or not np.any(c > 0):
            out[group] = float("nan")
            continue
        err = np.linalg.norm(proj.uv[rows] - np.nan_to_num(kp.uv), axis=1)
        out[group] = float(np.sum(c * err) / np.sum(c))
    return out


def build_problem(
    meas: Measurements,
    intrinsics: tuple[float, float, float, float],
    priors: Mapping[str, PriorBlock],
    image_size: tuple[int, int],
    projection_mode: str = projection.PERSPECTIVE,
    weights: terms.Weights | None = None,
    upper_body: str = "auto",
) -> FrameProblem:
    """A frame's problem; ``image_size`` (W, H) pixels; ``upper_body``: "auto" (the legs'
    vertical assumption where no knee or ankle is seen, :mod:`monocap.fit.upper_body`),
    "on" or "off". Keypoints outside the image are then dropped
    (:func:`monocap.fit.measurements.drop_outside_image`). The person's box is measured
    after that, as the paper's keypoint detector would box an upper body."""
    if upper_body not in ("auto", "on", "off"):
        raise ValueError(f"upper_body must be auto, on or off, not {upper_body!r}")
    weights = terms.Weights() if weights is None else weights
    upper = is_upper_body_only(meas, image_size) if upper_body == "auto" else upper_body == "on"
    if upper:
        meas = assume_vertical_legs(meas, weights.vertical_assumption, image_size)
    meas = drop_outside_image(meas, image_size)
    box = box_size(meas, float(image_size[1]))
    return FrameProblem(
        meas=meas,
        intrinsics=tuple(float(v) for v in intrinsics),
        box_px=box,
        projection=projection_mode,
        weights=weights,
        priors=dict(priors),
        upper_body=upper,
    )


class StageObjective:
    """:func:`frame_residuals`, stacked, for one problem, layout, masks and term selection,
    with what is constant among them worked out once: which keypoint rows and parts count,
    their targets and weights, the priors' constant Jacobians; and only the keypoints that
    count evaluated. ``objective(params)`` gives the residual vector (M,) and Jacobian (M, N)
    of :func:`monocap.fit.terms.stack` over :func:`frame_residuals` (same rows, same
    order, the same values to rounding: tests/fit/test_objective.py) less the ``exclude``d
    terms. ``model``: a :class:`monocap.fit.model.KeypointModel`.
    """

    def __init__(
        self,
        problem: FrameProblem,
        model,
        layout: ParamLayout,
        keypoint_masks: Mapping[str, np.ndarray] | None = None,
        part_masks: Mapping[str, np.ndarray] | None = None,
        include: Collection[str] | None = None,
        exclude: Collection[str] = (),
        extra_rows: Sequence[int] = (),
    ) -> None:
        """``extra_rows``: stacked keypoint rows evaluated whatever the terms use (refine's
        acceleration of the body keypoints reads them through :meth:`evaluate`)."""
        self.problem, self.model, self.layout = problem, model, layout
        include = None if include is None else frozenset(names.terms(include))
        exclude = frozenset(names.terms(exclude))

        def want(name: Term) -> bool:
            return (include is None or name in include) and name not in exclude

        w = problem.weights
        # 2D: (stacked keypoint row, detected uv, sqrt weight) of each residual pair.
        rows_2d, det, s_2d, w_2d = [], [], [], []
        # The rows evaluated: every row a group's masked terms could use, for each group with
        # a measurement in this frame (so the few row sets recur from frame to frame, and
        # the model's Jacobian plans for them are built once).
        evaluated = [np.zeros(0, np.int64), np.asarray(extra_rows, np.int64)]
        for group, kp in problem.meas.keypoints.items():
            sl = model.slices_2d.get(group)  # the detector's points where the model has them
            if sl is None or not want(Term.keypoints_2d(group)):
                continue
            conf = kp.conf
            if keypoint_masks is not None and group in keypoint_masks:
                conf = np.where(keypoint_masks[group], conf, 0.0)
            c = terms.valid_weights(conf, kp.uv)
            keep = np.flatnonzero(c > 0)
            if len(keep):
                allowed = np.ones(sl.stop - sl.start, bool)
                if keypoint_masks is not None and group in keypoint_masks:
                    allowed = np.asarray(keypoint_masks[group], bool)
                evaluated.append(sl.start + np.flatnonzero(allowed))
            rows_2d.append(sl.start + keep)
            det.append(kp.uv[keep])
            s_2d.append(
                np.sqrt(_weight_2d(group, w) * c[keep]) * (terms.REF_BOX_PX / problem.box_px)
            )
            w_2d.append(np.full(len(keep), _weight_2d(group, w)))
        # POF: (child row, parent row, unit target, sqrt weight) of each part's three rows.
        child, parent, hat, s_pof = [], [], [], []
        for group, parts in PART_GROUPS.items():
            sl = model.slices.get(group)
            po = problem.meas.pofs.get(group)
            if sl is None or not want(Term.pof(group)) or po is None:
                continue
            conf = po.conf
            if part_masks is not None and group in part_masks:
                conf = np.where(part_masks[group], conf, 0.0)
            c = terms.valid_weights(conf, po.dirs)
            t_norm = np.sqrt(np.einsum("pa,pa->p", po.dirs, po.dirs))
            c = np.where(t_norm > 1e-6, c, 0.0)
            keep = np.flatnonzero(c > 0)
            if len(keep):
                allowed = np.ones(len(parts), bool)
                if part_masks is not None and group in part_masks:
                    allowed = np.asarray(part_masks[group], bool)
                evaluated.append(sl.start + parts[allowed].reshape(-1))
            weight = w.pof_body if group is Group.body else w.pof_hand
            child.append(sl.start + parts[keep, 1])
            parent.append(sl.start + parts[keep, 0])
            hat.append(po.dirs[keep] / t_norm[keep, None])
            s_pof.append(np.sqrt(weight * c[keep] / 2.0))
        cat = np.concatenate
        i2d = cat(rows_2d) if rows_2d else np.zeros(0, np.int64)
        ich = cat(child) if child else np.zeros(0, np.int64)
        ipa = cat(parent) if parent else np.zeros(0, np.int64)
        # Only the rows that count are evaluated; the terms index into them.
        self.rows = tuple(int(r) for r in np.unique(cat(evaluated)))
        self._at = {r: i for i, r in enumerate(self.rows)}
        self.i2d, self.ich, self.ipa = (
            self.local_rows(i2d),
            self.local_rows(ich),
            self.local_rows(ipa),
        )
        self.det = cat(det) if det else np.zeros((0, 2))
        self.s_2d = cat(s_2d) if s_2d else np.zeros(0)
        # Each 2D pair's group weight: the residual's first 2 n_2d rows are the 2D pairs.
        self.weight_2d = cat(w_2d) if w_2d else np.zeros(0)
        self.n_2d = len(self.i2d)
        self.hat = cat(hat) if hat else np.zeros((0, 3))
        self.s_pof = cat(s_pof) if s_pof else np.zeros(0)
        self.weak = problem.projection != projection.PERSPECTIVE
        self.d_zref = zref_row(layout)
        # Priors: residual s A (x - mu) over their joints; their Jacobian is constant.
        free = set(layout.joints)
        self.priors = []
        for name, prior in problem.priors.items():
            if include is not None and not free.intersection(int(j) for j in prior.joints):
                continue
            if Term.prior(name) in exclude:
                continue
            s = np.sqrt(w.prior_hand if Group.parse(name).is_hand else w.prior_body)
            jac = s * (prior.A @ theta_selection(layout, prior.joints))
            self.priors.append((np.asarray(prior.joints), prior.mu, prior.A, s, jac))
        self.mixture = None
        mix_free = include is None or free.intersection(problem.mixture_joints)
        if problem.mixture is not None and mix_free and Term.body_learned_prior not in exclude:
            joints = np.asarray(problem.mixture_joints)
            self.mixture = (joints, theta_selection(layout, joints), np.sqrt(w.prior_learned))
        # Each component's Jacobian is constant: kept per component as the solve meets it.
        self._mixture_jac: dict[int, np.ndarray] = {}
        self.shape = None
        if want(Term.shape):
            centre = 0.0 if problem.shape_mean is None else problem.shape_mean
            jac = np.sqrt(w.shape) * block_selection(layout, "phi", model.model.n_shape)
            self.shape = (centre, jac)
        self.expression = None
        if want(Term.expression):
            n_sig = model.model.n_expr
            self.expression = np.sqrt(w.expression) * block_selection(layout, "sigma", n_sig)

    def __call__(self, params: BodyParams) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (M,) and Jacobian (M, N) at ``params`` (the class docstring)."""
        r, jac, _, _ = self.evaluate(params)
        return r, jac

    def local_rows(self, rows: Sequence[int]) -> np.ndarray:
        """Positions ``(R,) int64`` in :attr:`rows` of stacked keypoint ``rows`` (evaluated)."""
        return np.array([self._at[int(r)] for r in rows], dtype=np.int64)

    def evaluate(self, params: BodyParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Residuals (M,), Jacobian (M, N), and the evaluated keypoints :attr:`rows` (R, 3)
        metres with their Jacobian (R, 3, N)."""
        lay = self.layout
        n = lay.size
        rs, js = [], []
        pts, dpts = np.zeros((0, 3)), np.zeros((0, 3, n))
        if self.rows:
            if n:
                pts, dpts = self.model.evaluate_rows(params, lay, self.rows)
            else:
                pts = self.model.evaluate(params, lay).points[list(self.rows)]
                dpts = np.zeros((len(pts), 3, 0))
            if len(self.i2d):
                s = self.s_2d
                proj = projection.project(
                    pts[self.i2d], self.problem.projection, self.problem.intrinsics,
                    float(params.t[2]),
                )  # fmt: skip
                rs.append((s[:, None] * (proj.uv - self.det)).reshape(-1))
                jac = np.einsum("kab,kbn->kan", proj.d_points, dpts[self.i2d])
                if self.weak:
                    jac += proj.d_zref[:, :, None] * self.d_zref[None, None, :]
                jac *= s[:, None, None]
                js.append(jac.reshape(len(self.i2d) * 2, n))
            if len(self.ich):
                d = pts[self.ich] - pts[self.ipa]
                # np.linalg.norm(d, axis=1)'s own arithmetic, without its checks.
                length = np.maximum(np.sqrt(np.add.reduce(d * d, axis=1)), 1e-9)
                u = d / length[:, None]
                s = self.s_pof
                rs.append((s[:, None] * (u - self.hat)).reshape(-1))
                du = (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / length[:, None, None]
                dd = dpts[self.ich] - dpts[self.ipa]
                js.append(
                    (np.einsum("pab,pbn->pan", du, dd) * s[:, None, None]).reshape(3 * len(s), n)
                )
        theta = np.asarray(params.theta, float)
        for joints, mu, a, s, jac in self.priors:
            rs.append(s * (a @ (theta[joints].reshape(-1) - mu)))
            js.append(jac)
        if self.mixture is not None:
            joints, sel, s = self.mixture
            mix = self.problem.mixture
            r, k = mixture_values(mix, theta[joints].reshape(-1))
            if k not in self._mixture_jac:  # as terms.mixture_prior computes it
                self._mixture_jac[k] = s * (mixture_jacobian(mix, k) @ sel)
            rs.append(s * r)
            js.append(self._mixture_jac[k])
        if self.shape is not None:
            centre, jac = self.shape
            rs.append(
                np.sqrt(self.problem.weights.shape) * (np.asarray(params.phi, float) - centre)
            )
            js.append(jac)
        if self.expression is not None:
            rs.append(np.sqrt(self.problem.weights.expression) * np.asarray(params.sigma, float))
            js.append(self.expression)
        if not rs:
            return np.zeros(0), np.zeros((0, n)), pts, dpts
        return np.concatenate(rs), np.concatenate(js, axis=0), pts, dpts
