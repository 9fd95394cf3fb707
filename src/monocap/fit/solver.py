"""Staged Levenberg-Marquardt fitting of one frame (the paper's §5 "in multiple stages").

Against local minima the paper first fits the torso, then adds the limbs, then solves the
full objective. A :class:`StageSpec` names the stage, the body model's joint groups it
frees (cumulatively with the stages before it), whether t, phi and sigma are free, and
whether only the torso's keypoints and parts count. Each stage runs
Levenberg-Marquardt (:mod:`monocap.fit.lm`: MINPACK's algorithm, Cholesky steps) with the
analytic Jacobian of the body model.
A warm-started frame (initialised from the previous frame's result) skips the torso and
limb stages: they exist to escape the minima of a cold start.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from monocap.body.keypoints import ParamLayout
from monocap.body.model import BodyParams
from monocap.errors import FrameError
from monocap.fit import lm, names, terms
from monocap.fit.model import KeypointModel
from monocap.fit.objective import (
    FrameProblem,
    ModelKeypoints,
    StageObjective,
    frame_residuals,
    reprojection_errors,
)

log = logging.getLogger(__name__)


def _mask(n: int, on: list[int]) -> np.ndarray:
    out = np.zeros(n, dtype=bool)
    out[on] = True
    return out


# The torso stage: neck, shoulders, hips; parts neck -> shoulders, neck -> hips.
TORSO_KEYPOINTS = {"body": _mask(18, [1, 2, 5, 8, 11])}
TORSO_PARTS = {"body": _mask(17, [0, 3, 6, 9])}
# The palm: wrist and the five finger bases (HAND_KEYPOINTS 0, 1, 5, 9, 13, 17) and the
# parts wrist -> finger base. The fingers' rotations move none of them (a model whose hand
# group has metacarpals moves them a little), so the body stages see each hand through
# them and leave the fingers to the hand stages.
PALM_KEYPOINTS = _mask(21, [0, 1, 5, 9, 13, 17])
PALM_PARTS = _mask(20, [0, 4, 8, 12, 16])


COLD_ONLY_NAMES = ("torso", "limbs", "feet_init")

# A restart stage is solved a second time only when its warm solve ends this much above
# the previous frame's cost: on a real clip (Sports2D, 87 warm frames) the restart won
# by over 10 % in 7 of the 174 warm hand solves, 6 of them with the warm cost above 1.3x
# the previous frame's, where only 21 % of the solves are; the others cost a second solve
# for nothing (a hand stage is about half of a warm frame's time).
RESTART_COST_RATIO = 1.3


@dataclass(frozen=True)
class StageSpec:
    """One solver stage: its name, the joint groups it frees, and its free extras.

    ``terms``: when set, the only 2D/POF/regulariser terms the stage evaluates (with the
    priors over its free joints): for stages whose free parameters leave every other term
    constant. ``cold_only``: skipped when the frame is warm-started. ``restart``: when
    warm-started and the warm solve ends above :data:`RESTART_COST_RATIO` times the
    stage's cost in the previous frame (or that is unknown), also solve from the prior's
    mean for the stage's joints and keep the lower cost (a hand caught in a wrong minimum
    would otherwise stay there, frame after frame: fingers are many, small and fast).
    ``with_parents``: also free the joint each group hangs from (a hand's wrist, which
    moves only that hand's keypoints).
    """

    name: str
    groups: tuple[str, ...]
    translation: bool = True
    shape: bool = False
    expression: bool = False
    torso_only: bool = False
    palm_only: bool = False
    terms: tuple[str, ...] | None = None
    cold_only: bool = False
    restart: bool = False
    with_parents: bool = False
    max_nfev: int = 100
    ftol: float = 1e-6  # the LM's relative cost-reduction test (lm.LMOptions)

    def __post_init__(self) -> None:
        if self.terms is not None:  # a misspelt term would otherwise be silently left out
            object.__setattr__(self, "terms", names.terms(self.terms))


@dataclass(frozen=True)
class StageInfo:
    """What one stage did: residual evaluations, final cost 0.5*sum(r^2), scipy's status."""

    name: str
    nfev: int
    cost: float
    status: int


@dataclass(frozen=True)
class FrameFit:
    """One frame's result: parameters, term values, 2D errors (px), keypoints, convergence."""

    params: BodyParams
    terms: dict[str, float]
    reprojection_px: dict[str, float]
    keypoints: np.ndarray
    converged: bool
    stages: tuple[StageInfo, ...]
    # The keypoints' layout with the points the 2D terms compared (the detector's own where
    # the model has them): what the fit brought near the detections.
    compared_keypoints: np.ndarray | None = None


def default_stages(available: Sequence[str], shape: bool = False) -> tuple[StageSpec, ...]:
    """The paper's torso, limbs, then everything, over the joint groups ``available``.

    "Everything" is solved as blocks: all body joints and t (phi too with ``shape``)
    against the body, hand and face terms, the hands seen through their palms (which the
    fingers do not move); then the feet against the foot terms, sigma against the face
    terms, and each hand's fingers against that hand's terms: the only terms those
    parameters move. Splitting the fingers off keeps each least-squares problem
    small (MINPACK's LM costs O(M N^2) per step) without changing the objective.
    """

    def have(*names: str) -> tuple[str, ...]:
        return tuple(n for n in names if n in available)

    torso = have("root", "torso", "spine")
    limbs = torso + have("neck", "head", "arms", "legs")
    # Eye joints are left at rest: our face keypoints (lids, corners) do not see the gaze,
    # and without a prior those free directions only slow LM down.
    body = limbs + have("jaw")
    limb_terms = (
        "body_2d",
        "body_pof",
        "L_hand_2d",
        "R_hand_2d",
        "L_hand_pof",
        "R_hand_pof",
        "face_2d",
        "shape",
    )
    feet = have("feet", "toes")
    foot_terms = ("L_foot_2d", "R_foot_2d")
    stages = [
        StageSpec("torso", torso, torso_only=True, cold_only=True),
        StageSpec("limbs", limbs, palm_only=True, cold_only=True, terms=limb_terms),
    ]
    if feet:
        # The toes' short levers make their columns tiny, so the feet's joints are solved
        # apart (the body stage keeps its quick convergence); a cold start first places
        # them, so that the body stage can let the foot points turn the legs (their twist
        # decides where the toes point) without fighting feet still at rest.
        stages.append(
            StageSpec("feet_init", feet, translation=False, terms=foot_terms, cold_only=True)
        )
    stages.append(
        StageSpec(
            "body",
            body,
            shape=shape,
            palm_only=True,
            terms=limb_terms + (foot_terms if feet else ()),
        )
    )
    if feet:
        stages.append(StageSpec("feet", feet, translation=False, terms=foot_terms))
    stages += [
        # Expressions move only the face keypoints.
        StageSpec("face", (), translation=False, expression=True, terms=("face_2d", "expression")),
    ]
    for side in ("L", "R"):
        group = f"{side}_hand"
        if group in available:
            stages.append(
                StageSpec(
                    group,
                    (group,),
                    translation=False,
                    restart=True,
                    with_parents=True,
                    terms=(f"{group}_2d", f"{group}_pof"),
                )
            )
    return tuple(stages)


def stacked(
    problem: FrameProblem,
    mk: ModelKeypoints,
    layout: ParamLayout,
    params: BodyParams,
    torso_only: bool = False,
    palm_only: bool = False,
    exclude: tuple[str, ...] = (),
    include: tuple[str, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Residual vector (M,) and Jacobian (M, N) of the objective's terms.

    ``exclude``: names of terms to leave out (the sequence shape step counts R^phi once);
    ``include``: see :func:`monocap.fit.objective.frame_residuals`.
    """
    exclude = names.terms(exclude)
    kp_masks, part_masks = stage_masks(torso_only, palm_only)
    res = frame_residuals(problem, mk, layout, params, kp_masks, part_masks, include)
    return terms.stack([t for t in res if t.name not in exclude], layout.size)


def stage_masks(
    torso_only: bool, palm_only: bool
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The keypoint and part masks (per group, (K,) / (P,) bool) of a stage's flags."""
    kp_masks: dict[str, np.ndarray] = {}
    part_masks: dict[str, np.ndarray] = {}
    if torso_only:
        kp_masks.update(TORSO_KEYPOINTS)
        part_masks.update(TORSO_PARTS)
    if palm_only:
        kp_masks.update({"L_hand": PALM_KEYPOINTS, "R_hand": PALM_KEYPOINTS})
        part_masks.update({"L_hand": PALM_PARTS, "R_hand": PALM_PARTS})
    return kp_masks, part_masks


def stage_objective(
    problem: FrameProblem,
    model: KeypointModel,
    layout: ParamLayout,
    torso_only: bool = False,
    palm_only: bool = False,
    include: tuple[str, ...] | None = None,
    exclude: tuple[str, ...] = (),
) -> StageObjective:
    """:func:`stacked` as a :class:`monocap.fit.objective.StageObjective`: ``objective(params)``
    gives the same residuals and Jacobian, its constant work done once."""
    kp_masks, part_masks = stage_masks(torso_only, palm_only)
    return StageObjective(problem, model, layout, kp_masks, part_masks, include, exclude)


def solve_stage(
    problem: FrameProblem,
    model: KeypointModel,
    params: BodyParams,
    layout: ParamLayout,
    spec: StageSpec,
    *,
    jacobian: lm.Jacobian = lm.Jacobian.analytic,
    method: lm.Method = lm.Method.normal,
) -> tuple[BodyParams, StageInfo]:
    """Minimise the objective over ``layout``'s free parameters, the rest held at ``params``,
    with the stage's terms, masks and evaluation budget (``spec``); ``jacobian`` and
    ``method``: :class:`monocap.fit.lm.LMOptions`."""

    objective = stage_objective(problem, model, layout, spec.torso_only, spec.palm_only, spec.terms)

    def residuals(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return objective(layout.unpack(x, params))

    try:
        sol = lm.solve(
            residuals,
            layout.pack(params),
            lm.LMOptions(spec.max_nfev, ftol=spec.ftol, jacobian=jacobian, method=method),
        )
    except FrameError as err:
        raise FrameError(f"fit stage {spec.name}: {err}") from err
    return layout.unpack(sol.x, params), StageInfo(spec.name, sol.nfev, sol.cost, sol.status)


def fit_frame(
    problem: FrameProblem,
    model: KeypointModel,
    init: BodyParams,
    stages: Sequence[StageSpec],
    *,
    warm: bool = False,
    jacobian: lm.Jacobian = lm.Jacobian.analytic,
    previous_costs: Mapping[str, float] | None = None,
    method: lm.Method = lm.Method.normal,
) -> FrameFit:
    """Run ``stages`` in order (skipping the cold-only ones when ``warm``) from ``init``.

    ``previous_costs``: stage name -> its final cost in the previous frame (the fit
    record's ``stage_names`` / ``stage_cost``), which decides the restarts (StageSpec);
    ``method``: the LM implementation (:class:`monocap.fit.lm.Method`)."""
    previous_costs = {} if previous_costs is None else previous_costs
    params = init
    infos = []
    for spec in stages:
        if warm and spec.cold_only:
            continue
        layout = model.layout(
            spec.groups, spec.translation, spec.shape, spec.expression, spec.with_parents
        )
        best = solve_stage(problem, model, params, layout, spec, jacobian=jacobian, method=method)
        before = previous_costs.get(spec.name)
        if warm and spec.restart and (before is None or best[1].cost > RESTART_COST_RATIO * before):
            start = prior_mean(problem, params, model.layout(spec.groups, False).joints)
            got = solve_stage(problem, model, start, layout, spec, jacobian=jacobian, method=method)
            if got[1].cost < best[1].cost:
                best = got
        params, info = best
        log.debug(
            "stage %s: %d evaluations, cost %.4g, status %d",
            info.name,
            info.nfev,
            info.cost,
            info.status,
        )
        infos.append(info)
    return summarise(problem, model, params, tuple(infos))


def prior_mean(problem: FrameProblem, params: BodyParams, joints: Sequence[int]) -> BodyParams:
    """``params`` with ``joints`` set to their pose prior's mean (zero where none covers them)."""
    theta = np.array(params.theta, dtype=np.float64)
    wanted = {int(j) for j in joints}
    theta[sorted(wanted)] = 0.0
    for block in problem.priors.values():
        mu = np.asarray(block.mu, dtype=np.float64).reshape(-1, 3)
        for row, j in enumerate(block.joints):
            if int(j) in wanted:
                theta[int(j)] = mu[row]
    return params.replace(theta=theta)


def summarise(
    problem: FrameProblem, model: KeypointModel, params: BodyParams, infos: tuple[StageInfo, ...]
) -> FrameFit:
    """Term values, 2D errors and keypoints at ``params``."""
    fixed = model.layout((), translation=False)
    mk = model.evaluate(params, fixed)
    values = {r.name: r.value for r in frame_residuals(problem, mk, fixed, params)}
    return FrameFit(
        params=params,
        terms=values,
        reprojection_px=reprojection_errors(problem, mk, params.t),
        keypoints=mk.points[: model.points.n_points],  # the model's, not the detector's rows
        compared_keypoints=mk.compared(model.points.n_points),
        converged=bool(infos) and all(i.status > 0 for i in infos if i.name not in COLD_ONLY_NAMES),
        stages=infos,
    )
