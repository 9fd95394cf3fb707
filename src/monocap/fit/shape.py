"""One shape phi for the whole sequence (the paper's §3), estimated on a spread of frames.

The frames are chosen spread over the sequence: the selection is cut into ``n`` equal
blocks and each block gives its most confidently seen frame. Shape and poses are then
solved jointly by alternation, which converges to the same minimum as one big problem
at a fraction of its cost: fit each frame with phi fixed, then solve phi alone against
all chosen frames' terms at once (R^phi counted once, not once per frame), and repeat.
R^phi is centred on an adult of mean stature, or on ``--height`` with a stature term
(:mod:`monocap.fit.stature`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from monocap.body.model import BodyParams
from monocap.fit import lm
from monocap.fit.frame import FitSettings, fit_measurements
from monocap.fit.measurements import Measurements
from monocap.fit.model import KeypointModel
from monocap.fit.objective import FrameProblem
from monocap.fit.solver import stacked
from monocap.fit.stature import (
    HEIGHT_WEIGHT,
    shape_centre,
    stature,
    stature_axis,
    stature_gradient,
    with_stature,
)
from monocap.stage import FRAME_FAILURES

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ShapeEstimate:
    """``phi`` (S,); ``frames`` used (F,); the final joint objective ``cost`` (sum of r^2);
    ``fallback``: why the prior's centre was taken instead of an estimate ("" if not)."""

    phi: np.ndarray
    frames: tuple[int, ...]
    cost: float
    rounds: int
    fallback: str = ""


def spread_frames(confidence: Mapping[int, float], n: int) -> list[int]:
    """The most confident frame of each of ``n`` equal blocks of the sorted indices."""
    indices = sorted(i for i, c in confidence.items() if c > 0)
    if not indices:
        return []
    n = max(1, min(n, len(indices)))
    blocks = np.array_split(np.asarray(indices), n)
    return [int(max(b, key=lambda i: (confidence[int(i)], -int(i)))) for b in blocks if len(b)]


def _phi_step(
    model: KeypointModel,
    problems: Sequence[FrameProblem],
    poses: Sequence[BodyParams],
    phi: np.ndarray,
    weight: float,
    max_nfev: int,
    height: float | None = None,
) -> tuple[np.ndarray, float]:
    """Solve phi alone against every frame's terms, poses held fixed; R^phi about the
    adult (or ``height``) centre, and with ``height`` its stature term (fit.stature)."""
    layout = model.layout((), translation=False, shape=True)
    n_s = len(phi)
    centre = shape_centre(model.model, height)

    def fun_jac(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rs, js = [np.sqrt(weight) * (x - centre)], [np.sqrt(weight) * np.eye(n_s)]
        if height is not None:
            s = np.sqrt(HEIGHT_WEIGHT)
            rs.append(np.array([s * (stature(model.model, x) - height)]))
            js.append(s * stature_gradient(model.model, x)[None, :])
        for prob, pose in zip(problems, poses, strict=True):
            p = pose.replace(phi=x)
            # The frame's own copy of R^phi is dropped: the sequence counts it once.
            r, jac = stacked(
                prob, model.evaluate(p, layout), layout, p, torso_only=False, exclude=("shape",)
            )
            rs.append(r)
            js.append(jac)
        return np.concatenate(rs), np.concatenate(js)

    # scipy's default tolerances, as this step always had.
    sol = lm.solve(fun_jac, phi, lm.LMOptions(max_nfev, xtol=1e-8, ftol=1e-8))
    return sol.x, float(2.0 * sol.cost)


def estimate_shape(
    model: KeypointModel,
    frames: Mapping[int, Measurements],
    intrinsics: tuple[float, float, float, float],
    image_size: tuple[int, int],
    settings: FitSettings,
    rounds: int = 2,
) -> ShapeEstimate:
    """Shape shared by ``frames`` (index -> measurements), by alternation (module docs).

    An estimate further than :data:`PLAUSIBLE_SD` from the prior's centre in any component
    gives way to the centre, with no frames."""
    if model.model.n_shape == 0 or not frames:
        phi = np.array(shape_centre(model.model, settings.height))
        return ShapeEstimate(phi, tuple(sorted(frames)), 0.0, 0)
    order = sorted(frames)
    phi = np.array(shape_centre(model.model, settings.height))
    poses: list[BodyParams | None] = [None] * len(order)
    # Each frame's stage costs in the round before: a warm refit restarts a stage (the
    # hands) only where its cost grew, as from frame to frame (fit_frame), not every round.
    stage_costs: list[dict[str, float] | None] = [None] * len(order)
    cost = float("nan")
    done = 0
    for done in range(1, rounds + 1):
        problems = []
        kept: list[int] = []
        for k, i in enumerate(order):
            # Phi is free per frame in the first round, so poses start from a fair shape.
            try:
                fit, prob, _ = fit_measurements(
                    model,
                    frames[i],
                    intrinsics,
                    image_size,
                    phi,
                    settings,
                    previous=poses[k],
                    free_shape=done == 1,
                    previous_stage_costs=stage_costs[k],
                )
            except FRAME_FAILURES as err:
                # One unusable frame must not stop the sequence: the others set the shape.
                log.warning("shape: frame %d left out: %s", i, err)
                continue
            poses[k] = fit.params
            stage_costs[k] = {st.name: st.cost for st in fit.stages}
            problems.append(prob)
            kept.append(k)
        if len(kept) < len(order):
            order = [order[k] for k in kept]
            poses = [poses[k] for k in kept]
            stage_costs = [stage_costs[k] for k in kept]
        if not order:
            log.warning("shape: no chosen frame could be fitted; using the prior's centre")
            centre = np.array(shape_centre(model.model, settings.height))
            return ShapeEstimate(centre, (), float("nan"), done, "no chosen frame fitted")
        if done == 1:
            phi = np.mean([p.phi for p in poses], axis=0)
        new_phi, cost = _phi_step(
            model, problems, poses, phi, settings.weights.shape, settings.max_nfev, settings.height
        )
        moved = float(np.max(np.abs(new_phi - phi)))
        phi = new_phi
        log.info("shape round %d: cost %.4g, phi moved %.3g", done, cost, moved)
        if moved < 1e-3:
            break
    centre = np.array(shape_centre(model.model, settings.height))
    if np.max(np.abs(phi - centre)) > PLAUSIBLE_SD:
        # No adult is built so: the detections pulled the shape there (on the validation
        # upper-body sit, frames with a knee guessed inside the image: |phi| 16, stature
        # 1.21 m; the prior's centre fits that render 6 mm better, docs/fit.md "Scale").
        log.warning(
            "shape estimate %.1f standard deviations from the prior's centre: using the centre",
            float(np.max(np.abs(phi - centre))),
        )
        return ShapeEstimate(centre, (), cost, done, "implausible estimate")
    if settings.height is not None:  # exactly the given stature (the term leaves ~1 mm)
        phi = with_stature(model.model, phi, settings.height, stature_axis(model.model))
    return ShapeEstimate(phi, tuple(order), cost, done)


# An estimate further than this from the prior's centre in any component (standard
# deviations of the body model's population) is taken for the detections' error, not a body:
# on the 11 validation renders the estimates stay within 1.3 of it but for one at 10-11.
PLAUSIBLE_SD = 5.0


# Shape coefficients are in standard deviations of the body model's population (phi ~
# N(0, I)); past this a body is no human shape, and a file holding it is broken.
PHI_LIMIT = 50.0


def check_phi(phi: np.ndarray, n_shape: int, where: str) -> np.ndarray:
    """``phi`` as (S,) float64; ValueError naming ``where`` when its size or values are wrong.

    Values must be finite and within +-PHI_LIMIT (standard deviations).
    """
    try:
        phi = np.asarray(phi, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: shape coefficients are not numbers") from err
    if len(phi) != n_shape:
        raise ValueError(f"{where}: shape has {len(phi)} components, the model {n_shape}")
    if not np.all(np.isfinite(phi)):
        raise ValueError(f"{where}: shape coefficients are not finite (NaN or inf)")
    if np.max(np.abs(phi), initial=0.0) > PHI_LIMIT:
        raise ValueError(
            f"{where}: shape coefficient {np.max(np.abs(phi)):.3g} is out of range "
            f"(|phi| <= {PHI_LIMIT:g} standard deviations)"
        )
    return phi
