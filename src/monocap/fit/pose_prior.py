"""Which pose prior a fit uses: the anatomical Gaussian, the learned mixture, or both.

``anatomical``: the body model's own blocks (:mod:`monocap.body.prior`: anatomical ranges).
``learned``: the Gaussian mixture learned from CMU motion capture
(:mod:`monocap.body.mixture`) over the joints it covers, the anatomical Gaussian kept for
the body joints it leaves out (root rows are zero anyway; clavicles, toes). ``both``: the
mixture added to the full anatomical prior. A body model without the mixture's joints (the
mixture was learned on the default model's rig) keeps the anatomical prior.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from monocap.body.mixture import PoseMixture, load_mixture
from monocap.body.model import BodyModel, PriorBlock
from monocap.fit.objective import FrameProblem

log = logging.getLogger(__name__)

POSE_PRIORS: tuple[str, ...] = ("anatomical", "learned", "both")


def without_joints(block: PriorBlock, joints: set[int]) -> PriorBlock:
    """The block restricted to its joints outside ``joints``; ``A`` must be block diagonal
    per joint (as :func:`monocap.body.prior.gaussian_block` builds it)."""
    keep = [i for i, j in enumerate(block.joints) if int(j) not in joints]
    cols = np.asarray([3 * i + c for i in keep for c in range(3)], dtype=np.int64)
    return PriorBlock(
        joints=np.asarray(block.joints)[keep], mu=block.mu[cols], A=block.A[np.ix_(cols, cols)]
    )


def with_pose_prior(
    problem: FrameProblem, model: BodyModel, choice: str, mixture: PoseMixture | None = None
) -> FrameProblem:
    """``problem`` with the pose prior ``choice`` (:data:`POSE_PRIORS`); ``mixture``: the
    learned prior to use (default: the one shipped in ``monocap/data``)."""
    if choice not in POSE_PRIORS:
        raise ValueError(f"pose prior must be one of {', '.join(POSE_PRIORS)}, not {choice!r}")
    if choice == "anatomical":
        return problem
    mix = load_mixture() if mixture is None else mixture
    if not set(mix.joint_names) <= set(model.joint_names):
        # Learned on the default model's rig: another rig (adam, a test model) keeps the
        # anatomical prior.
        log.debug("model %r lacks the learned prior's joints: anatomical prior", model.name)
        return problem
    joints = tuple(int(j) for j in mix.joints(model))
    priors = dict(problem.priors)
    if choice == "learned" and "body" in priors:
        priors["body"] = without_joints(priors["body"], set(joints))
    return dataclasses.replace(problem, priors=priors, mixture=mix, mixture_joints=joints)
