"""Fit one frame: settings, warm or cold start, and the retry that guards a warm start."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from monocap.body.model import BodyParams
from monocap.fit import projection, terms
from monocap.fit.init import initial_params
from monocap.fit.measurements import Measurements
from monocap.fit.model import KeypointModel
from monocap.fit.objective import FrameProblem, build_problem
from monocap.fit.pof_source import DEFAULT_POF_SOURCE, POF_SOURCES
from monocap.fit.pose_prior import POSE_PRIORS, with_pose_prior
from monocap.fit.solver import FrameFit, default_stages, fit_frame
from monocap.fit.stature import HEIGHT_RANGE_M, shape_centre

log = logging.getLogger(__name__)

# A warm start is treated as lost (a cut, a fast move), the frame refitted cold and the
# better of the two kept, when its body keypoints end further off than this (reference
# pixels, see monocap.fit.terms), or when its objective ends above WARM_RETRY_COST_RATIO
# times the previous frame's (plus WARM_RETRY_COST_SLACK, paper units): consecutive frames
# of one motion cost about the same, a wrong minimum (a limb or the body turned round)
# costs many times more.
WARM_RETRY_REF_PX = 15.0
WARM_RETRY_COST_RATIO = 3.0
WARM_RETRY_COST_SLACK = 50.0


@dataclass(frozen=True)
class FitSettings:
    """Options of ``monocap fit`` that change results (all are fingerprinted)."""

    projection: str = projection.PERSPECTIVE
    upper_body: str = "auto"
    weights: terms.Weights = field(default_factory=terms.Weights)
    max_nfev: int = 100
    # Each stage's LM stops once a step lowers the cost by under this fraction (MINPACK's
    # ftol): 1e-6 spent a third of the evaluations within 1e-4 of the final cost, for the
    # same validation scores (docs/fit.md, "What runs").
    ftol: float = 1e-4
    pose_prior: str = "learned"  # monocap.fit.pose_prior.POSE_PRIORS; measured best (docs/fit.md)
    height: float | None = None  # the subject's stature when known, metres (fit.stature)
    # Where the body's POF targets come from (monocap.fit.pof_source), and the factor on the
    # lifter's confidences against MediaPipe's.
    pof_source: str = DEFAULT_POF_SOURCE
    lifter_weight: float = 1.0

    def __post_init__(self) -> None:
        if self.pof_source not in POF_SOURCES:
            raise ValueError(f"pof_source must be one of {POF_SOURCES}")
        if not 0 < self.ftol < 1:
            raise ValueError("ftol must be between 0 and 1")
        if not self.lifter_weight >= 0:
            raise ValueError("lifter_weight must be >= 0")
        if self.projection not in projection.MODES:
            raise ValueError(f"projection must be one of {projection.MODES}")
        if self.upper_body not in ("auto", "on", "off"):
            raise ValueError("upper_body must be auto, on or off")
        if self.pose_prior not in POSE_PRIORS:
            raise ValueError(f"pose_prior must be one of {POSE_PRIORS}")
        lo, hi = HEIGHT_RANGE_M
        if self.height is not None and not lo <= self.height <= hi:
            raise ValueError(f"height must be between {lo} and {hi} m, not {self.height}")

    def to_dict(self) -> dict:
        return asdict(self)


def total(fit: FrameFit) -> float:
    """The objective's value: the sum of all terms."""
    return float(sum(fit.terms.values()))


def fit_measurements(
    model: KeypointModel,
    meas: Measurements,
    intrinsics: tuple[float, float, float, float],
    image_size: tuple[int, int],
    phi: np.ndarray,
    settings: FitSettings,
    previous: BodyParams | None = None,
    free_shape: bool = False,
    previous_cost: float | None = None,
    previous_stage_costs: Mapping[str, float] | None = None,
) -> tuple[FrameFit, FrameProblem, bool]:
    """Fit ``meas`` with shape ``phi`` (fixed unless ``free_shape``).

    Starts from ``previous`` (warm: the cold-only stages skipped) when given, else cold.
    ``previous_cost``: the previous frame's objective, for the lost-warm-start test;
    ``previous_stage_costs``: its stages' final costs, for the restarts (``fit_frame``).
    Returns the fit, its problem and whether the kept result is the warm one.
    """
    problem = build_problem(
        meas,
        intrinsics,
        model.model.prior,
        image_size,
        settings.projection,
        settings.weights,
        settings.upper_body,
    )
    problem = with_pose_prior(problem, model.model, settings.pose_prior)
    problem = replace(problem, shape_mean=shape_centre(model.model, settings.height))
    stages = tuple(
        replace(s, max_nfev=settings.max_nfev, ftol=settings.ftol)
        for s in default_stages(tuple(model.model.joint_groups), shape=free_shape)
    )
    phi = np.asarray(phi, dtype=np.float64)
    if previous is not None:
        init = previous.replace(phi=phi)
        warm = fit_frame(
            problem, model, init, stages, warm=True, previous_costs=previous_stage_costs
        )
        err = warm.reprojection_px.get("body", np.nan) * terms.REF_BOX_PX / problem.box_px
        jump = previous_cost is not None and total(warm) > (
            WARM_RETRY_COST_RATIO * previous_cost + WARM_RETRY_COST_SLACK
        )
        if warm.converged and not err > WARM_RETRY_REF_PX and not jump:
            return warm, problem, True
        log.info(
            "warm start lost (body error %.1f reference px, objective %.4g after %s); "
            "refitting cold",
            err,
            total(warm),
            previous_cost,
        )
        cold = fit_frame(
            problem, model, initial_params(model, problem.meas, intrinsics, phi), stages
        )
        return (warm, problem, True) if total(warm) <= total(cold) else (cold, problem, False)
    cold = fit_frame(problem, model, initial_params(model, problem.meas, intrinsics, phi), stages)
    return cold, problem, False
