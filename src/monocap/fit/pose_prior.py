"""Which pose prior a fit uses: the anatomical Gaussian, the learned mixture, or both.

``anatomical``: the body model's own blocks (:mod:`monocap.body.prior`: anatomical ranges).
``learned``: the Gaussian mixture learned from CMU motion capture
(:mod:`monocap.body.mixture`) over the joints it covers, the anatomical Gaussian kept for
the body joints it leaves out (root rows are zero anyway; clavicles, toes). ``both``: the
mixture added to the full anatomical prior. A body model without the mixture's joints (the
mixture was learned on the default model's rig) keeps the anatomical prior.

With ``learned`` and ``both`` the anatomical block's clavicles are also centred where real
motion puts them (:func:`clavicle_mean`): the mixture leaves them out because they are rigid
in every CMU take, but rigid at about 40 degrees from the rest pose (shoulders 13-15 %
narrower than at rest), not at the anatomical prior's zero; a fit whose shoulders are too
wide covers the detected shoulders only further away (docs/fit.md, "Scale").
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
from pathlib import Path

import numpy as np

from monocap.body.mixture import PoseMixture, default_mixture_path, load_mixture
from monocap.body.model import BodyModel, PriorBlock
from monocap.fit.objective import FrameProblem

log = logging.getLogger(__name__)

POSE_PRIORS: tuple[str, ...] = ("anatomical", "learned", "both")
CLAVICLE_PRIOR = Path(__file__).resolve().parent.parent / "data" / "clavicle_prior.json"
# Mirroring left <-> right (x -> -x) maps an axis-angle vector (x, y, z) to (x, -y, -z).
_MIRROR = np.array([1.0, -1.0, -1.0])


@functools.lru_cache(maxsize=4)
def clavicle_mean(path: Path = CLAVICLE_PRIOR) -> dict[str, np.ndarray]:
    """Joint name -> mean axis-angle (3,) radians of the clavicles over CMU training-subject
    retargets (``src/monocap/data/clavicle_prior.json``, tools/clavicle_prior.py); the right
    one is the left mirrored."""
    doc = json.loads(Path(path).read_text())
    try:
        left = np.asarray(doc["mean_axis_angle"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: mean_axis_angle must be 3 finite numbers") from err
    if left.shape != (3,) or not np.all(np.isfinite(left)):
        raise ValueError(f"{path}: mean_axis_angle must be 3 finite numbers")
    return {str(doc["joint"]): left, str(doc["mirrored"]): left * _MIRROR}


def recentred(block: PriorBlock, model: BodyModel, means: dict[str, np.ndarray]) -> PriorBlock:
    """``block`` with the mean of each joint named in ``means`` (that model has) replaced."""
    names = list(model.joint_names)
    rows = {int(j): i for i, j in enumerate(block.joints)}
    mu = np.array(block.mu, dtype=np.float64)
    for name, value in means.items():
        j = names.index(name) if name in names else -1
        if j in rows:
            mu[3 * rows[j] : 3 * rows[j] + 3] = value
    return PriorBlock(joints=block.joints, mu=mu, A=block.A)


def without_joints(block: PriorBlock, joints: set[int]) -> PriorBlock:
    """The block restricted to its joints outside ``joints``; ``A`` must be block diagonal
    per joint (as :func:`monocap.body.prior.gaussian_block` builds it)."""
    keep = [i for i, j in enumerate(block.joints) if int(j) not in joints]
    cols = np.asarray([3 * i + c for i in keep for c in range(3)], dtype=np.int64)
    return PriorBlock(
        joints=np.asarray(block.joints)[keep], mu=block.mu[cols], A=block.A[np.ix_(cols, cols)]
    )


@functools.lru_cache(maxsize=4)
def prior_digest(choice: str) -> str | None:
    """16 hex digits of the shipped data files the pose prior ``choice`` reads (the learned
    mixture and the clavicles' centre), None for ``anatomical``: they enter the fit's
    settings, so a new shipped prior makes earlier fit records stale."""
    if choice == "anatomical":
        return None
    parts = (default_mixture_path().read_bytes(), CLAVICLE_PRIOR.read_bytes())
    return hashlib.sha256(b"\0".join(parts)).hexdigest()[:16]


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
    if "body" in priors:
        priors["body"] = recentred(priors["body"], model, clavicle_mean())
    if choice == "learned" and "body" in priors:
        priors["body"] = without_joints(priors["body"], set(joints))
    return dataclasses.replace(problem, priors=priors, mixture=mix, mixture_joints=joints)
