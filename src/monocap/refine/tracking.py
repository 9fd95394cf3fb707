"""One step of texture-consistency tracking (the paper's eq. 11-15).

Given frame i (its image and refined parameters) and frame i+1 (its image, fitted
parameters and detections), :meth:`Tracker.step` extracts the texture T_i of frame i's
visible surface, renders frame i+1's fitted mesh with it (the *synthetic image*), takes the
Farneback flow from the synthetic image to I_{i+1} at the visible tracked vertices, and
minimises

    F+ = w_tex F_tex + w_dz F_dz + F_POF + F^F  (+ the fit's pose prior, see below)

over the body and hand pose and the translation, from the fit result, with the shape
fixed and the expression frozen (as the paper does).

Units and weights. F_tex is measured in reference pixels like the fit's 2D terms
(:mod:`monocap.fit.terms`) and *averaged* over the tracked vertices (the paper sums; with
the mean, the balance with the other terms does not change with how many vertices are
visible). F_dz uses centimetres, the unit of the paper's Adam model, for the z of the 18
body keypoints against frame i's refined ones, with the paper's w_dz = 0.25. F_POF keeps
the paper's refinement ratio 25 : 1 : 1 (body, left, right hand) at 16 times its scale,
400 : 16 : 16: the paper's weights balance an F_tex summed over its visible vertices, ours is
a mean, and on our synthetic sequences (tests/refine) 400 gave lower acceleration, MPJPE and
PA-MPJPE than 25 or 100. F^F is the fit's face term, averaged over the face points like
F_tex. The fit's pose prior is added (not in the paper's F+, see RefineSettings).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import least_squares

from monocap.body import BodyParams, rest_vertices, skin_mesh
from monocap.body.keypoints import JacobianPlan, points_and_jacobian, vertex_point_set
from monocap.fit import projection, terms
from monocap.fit.model import KeypointModel
from monocap.fit.objective import FrameProblem, frame_residuals
from monocap.refine.flow import FlowSettings, FlowTargets, flow_targets
from monocap.render import (
    Texture,
    crop_window,
    extract_texture,
    fill_texture_holes,
    project_points,
    rasterize,
    rasterize_uv,
    render_textured,
    vertex_visibility,
)

log = logging.getLogger(__name__)

CM = 100.0  # metres -> centimetres, the paper's (Adam's) unit for F_dz


@dataclass(frozen=True)
class RefineSettings:
    """Options of ``monocap refine`` that change results (all are fingerprinted)."""

    w_tex: float = 1.0
    w_dz: float = 0.25
    pof_body: float = 400.0
    pof_hand: float = 16.0
    face: float = 1.0
    # Not in the paper's F+: the fit's pose prior, weighted like one keypoint's worth of the
    # fit's 2D term (200 / 18 for the body). Without it, joints that few tracked vertices see
    # (toes, neck twist) drift in LM's null space.
    prior_body: float = 11.0
    prior_hand: float = 0.5
    n_vertices: int = 1500
    texture_size: int = 512
    margin_px: int = 16
    max_nfev: int = 30
    min_tracked: int = 30
    # Joint groups refined; the hands' fingers keep their fit result (they follow the
    # wrists): freeing their 120 parameters made each LM step 7x slower for little change.
    free_groups: tuple[str, ...] = ("body",)
    flow: FlowSettings = field(default_factory=FlowSettings)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class StepResult:
    """Frame i+1's refined parameters, or its fit result when tracking failed.

    ``fallback`` is True when the flow was implausible (tracking lost) and ``params`` are
    the fit's; ``n_tracked`` vertices entered F_tex; ``flow`` the flow's statistics.
    """

    params: BodyParams
    fallback: bool
    reason: str
    n_tracked: int
    flow: FlowTargets | None
    cost: float
    nfev: int


def spread_vertices(vertices: np.ndarray, n: int) -> np.ndarray:
    """``(n,) int64`` indices of ``vertices`` ``(V, 3)`` spread over the surface.

    Farthest-point sampling from the vertex nearest the centroid: deterministic, and each
    new vertex is the one farthest from all chosen so far.
    """
    v = np.asarray(vertices, float)
    n = min(int(n), len(v))
    chosen = np.empty(n, np.int64)
    chosen[0] = int(np.argmin(np.linalg.norm(v - v.mean(axis=0), axis=1)))
    dist = np.linalg.norm(v - v[chosen[0]], axis=1)
    for k in range(1, n):
        chosen[k] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(v - v[chosen[k]], axis=1))
    return np.sort(chosen)


class Tracker:
    """Per-model precomputations (tracked vertices, UV raster, Jacobian plan) and the step."""

    def __init__(self, kmodel: KeypointModel, settings: RefineSettings | None = None) -> None:
        self.kmodel = kmodel
        self.settings = settings or RefineSettings()
        m = kmodel.model
        zero = BodyParams.zeros(m)
        self.vertex_ids = spread_vertices(rest_vertices(m, zero.phi), self.settings.n_vertices)
        groups = tuple(g for g in self.settings.free_groups if g in m.joint_groups)
        self.layout = kmodel.layout(groups, translation=True)
        ts = self.settings.texture_size
        self.uv_fragments = rasterize_uv(m.uv, m.uv_faces, (ts, ts))
        self.weights = terms.Weights(
            pof_body=self.settings.pof_body,
            pof_hand=self.settings.pof_hand,
            keypoints_face=self.settings.face,
            prior_body=self.settings.prior_body,
            prior_hand=self.settings.prior_hand,
        )

    # -- rendering -----------------------------------------------------------------------

    def _raster(self, verts: np.ndarray, camera, size: tuple[int, int]):
        win = crop_window(project_points(verts, camera), size, self.settings.margin_px)
        return rasterize(verts, self.kmodel.model.faces, camera, win, cull_backfaces=True)

    def texture(self, image: np.ndarray, params: BodyParams, camera) -> Texture:
        """Texture T_i of ``image`` over the visible surface of ``params``' mesh."""
        verts = skin_mesh(self.kmodel.model, params)
        frags = self._raster(verts, camera, (image.shape[1], image.shape[0]))
        tex = extract_texture(
            image, verts, self.kmodel.model.faces, camera, self.uv_fragments, fragments=frags
        )
        return fill_texture_holes(tex)

    def synthetic(self, image: np.ndarray, params: BodyParams, texture: Texture, camera):
        """The synthetic image of ``params``' mesh with ``texture``, over ``image``.

        Returns (synthetic (H, W, 3) uint8, rendered (H, W) bool, window, vertices (V, 3),
        fragments). Where the mesh is not drawn the synthetic image shows ``image`` itself,
        so the background contributes zero flow.
        """
        m = self.kmodel.model
        verts = skin_mesh(m, params)
        frags = self._raster(verts, camera, (image.shape[1], image.shape[0]))
        rend = render_textured(
            verts, m.faces, m.uv, m.uv_faces, texture, camera, frags.window, fragments=frags
        )
        synth = image.copy()
        crop = synth[frags.window.slices]
        crop[rend.mask] = np.clip(np.rint(rend.rgb[rend.mask]), 0, 255).astype(np.uint8)
        drawn = np.zeros(image.shape[:2], bool)
        drawn[frags.window.slices] = rend.mask
        return synth, drawn, frags.window, verts, frags

    # -- the step ------------------------------------------------------------------------

    def step(
        self,
        image_prev: np.ndarray,
        params_prev: BodyParams,
        image: np.ndarray,
        params_fit: BodyParams,
        problem: FrameProblem,
        z_prev: np.ndarray,
    ) -> StepResult:
        """Refine frame i+1 (``image``, ``params_fit``) from frame i (see module docstring).

        ``z_prev`` ``(18,)`` metres: z of frame i's refined body keypoints.
        """
        s = self.settings
        cam = problem.intrinsics
        tex = self.texture(image_prev, params_prev, cam)
        synth, drawn, win, verts, frags = self.synthetic(image, params_fit, tex, cam)
        visible = vertex_visibility(verts, cam, frags)[self.vertex_ids]
        pts = project_points(verts[self.vertex_ids], cam)
        flow = flow_targets(synth, image, drawn, win, pts[visible], s.flow)
        tracked = np.zeros(len(self.vertex_ids), bool)
        tracked[np.flatnonzero(visible)[flow.valid]] = True
        targets = np.full((len(self.vertex_ids), 2), np.nan)
        targets[np.flatnonzero(visible)] = flow.targets
        n = int(tracked.sum())
        if not flow.plausible or n < s.min_tracked:
            reason = "implausible flow" if not flow.plausible else f"only {n} vertices tracked"
            return StepResult(params_fit, True, reason, n, flow, float("nan"), 0)
        params, cost, nfev = self._solve(params_fit, problem, tracked, targets[tracked], z_prev)
        return StepResult(params, False, "", n, flow, cost, nfev)

    def plan(self, tracked: np.ndarray) -> JacobianPlan:
        """Jacobian plan of the tracked vertices (``tracked``: (N,) bool over vertex_ids)."""
        points = vertex_point_set(self.kmodel.model, self.vertex_ids[tracked])
        return JacobianPlan.build(self.kmodel.model, points, self.layout)

    def residuals(
        self,
        params: BodyParams,
        problem: FrameProblem,
        plan: JacobianPlan,
        targets: np.ndarray,
        z_prev: np.ndarray,
    ) -> list[terms.Residual]:
        """The named terms of F+ at ``params``: ``tex``, ``dz``, POF and face terms.

        ``plan`` covers the tracked vertices, ``targets`` ``(N, 2)`` their flow targets.
        """
        s = self.settings
        scale = terms.REF_BOX_PX / problem.box_px
        verts, d_verts = points_and_jacobian(self.kmodel.model, params, plan)
        proj = projection.perspective(verts, *problem.intrinsics)
        k = len(verts)
        w = np.sqrt(s.w_tex / max(k, 1)) * scale
        r_tex = w * (proj.uv - targets)
        j_tex = w * np.einsum("kab,kbn->kan", proj.d_points, d_verts)
        out = [terms.Residual("tex", r_tex.reshape(-1), j_tex.reshape(2 * k, -1))]
        mk = self.kmodel.evaluate(params, self.layout)
        body = mk.slices["body"]
        wz = np.sqrt(s.w_dz) * CM
        out.append(
            terms.Residual("dz", wz * (mk.points[body, 2] - z_prev), wz * mk.d_points[body, 2, :])
        )
        # POF, face and prior terms with the refinement's weights.
        refine_problem = FrameProblem(
            problem.meas,
            problem.intrinsics,
            problem.box_px,
            problem.projection,
            self.weights,
            problem.priors,
            problem.upper_body,
        )
        out += frame_residuals(
            refine_problem,
            mk,
            self.layout,
            params,
            include={"body_pof", "L_hand_pof", "R_hand_pof"},
        )
        face_only = dataclasses.replace(refine_problem, priors={})  # priors are in already
        for f in frame_residuals(face_only, mk, self.layout, params, include={"face_2d"}):
            n_face = max(len(f.r) // 2, 1)  # averaged, like F_tex
            out.append(terms.Residual(f.name, f.r / np.sqrt(n_face), f.jac / np.sqrt(n_face)))
        return out

    def _solve(
        self,
        init: BodyParams,
        problem: FrameProblem,
        tracked: np.ndarray,
        targets: np.ndarray,
        z_prev: np.ndarray,
    ) -> tuple[BodyParams, float, int]:
        layout = self.layout
        plan = self.plan(tracked)
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = x.tobytes()
            if key not in cache:
                cache.clear()
                res = self.residuals(layout.unpack(x, init), problem, plan, targets, z_prev)
                r, jac = terms.stack(res, layout.size)
                if len(r) < layout.size:  # MINPACK's LM needs rows >= unknowns
                    pad = layout.size - len(r)
                    r = np.concatenate([r, np.zeros(pad)])
                    jac = np.concatenate([jac, np.zeros((pad, layout.size))])
                cache[key] = (r, jac)
            return cache[key]

        x0 = layout.pack(init)
        sol = least_squares(
            lambda x: evaluate(x)[0],
            x0,
            jac=lambda x: evaluate(x)[1],
            method="lm",
            max_nfev=self.settings.max_nfev,
            xtol=1e-5,
            ftol=1e-5,
        )
        return layout.unpack(sol.x, init), float(sol.cost), int(sol.nfev)
