"""Pose prior: a Gaussian ``||A (theta - mu)||^2`` (the paper's form), and joint ranges.

There is no motion-capture data here to learn from, so the default prior is built from
anatomical ranges of motion: each joint gets an anatomical frame (columns: twist axis along
the bone, flexion axis, abduction axis) and a range [lo, hi] per axis. The Gaussian has mean
0 (the rest pose) and, per axis, standard deviation (hi - lo) / 4, so the range spans about
+-2 sigma (linear in theta: the frame components of an axis-angle vector). The frames and
ranges are stored in the model file too (``limit_frames``, ``limit_lower``, ``limit_upper``):
the synthetic motions keep to them (:mod:`monocap.evaluate.motion`); the fit's prior term is
:func:`monocap.fit.terms.gaussian_prior` on ``mu`` and ``A``, which a learned prior can
replace in the model file.

Ranges (degrees) follow the American Academy of Orthopaedic Surgeons' average ranges of
motion (AAOS, *Joint Motion: Method of Measuring and Recording*, 1965, as tabulated in
Norkin & White, *Measurement of Joint Motion: A Guide to Goniometry*, 5th ed., 2016), split
evenly where our rig has several bones for one anatomical joint (spine, neck) and measured
from the rig's rest pose (arms about 45 degrees abducted). Signs are for the subject's left
side in the model frame (x left, y down, z back); the right side mirrors twist and abduction.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from monocap.body.model import PriorBlock

# name pattern -> ((twist lo, hi), (flex lo, hi), (abduct lo, hi)) in degrees, left side.
# Flexion is positive when it is for knee, spine, neck, ankle (plantar) and toes in this
# frame, negative for hip, shoulder and elbow (the limb moves forward, towards -z).
RANGES_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "spine": ((-10, 10), (-8, 20), (-10, 10)),  # 4 segments share ~40 twist, ~80 flex, ~35 bend
    "neck01": ((-45, 45), (-35, 25), (-25, 25)),  # cervical 80 rot, 45 flex, 60 ext, 45 bend
    "head": ((-25, 25), (-25, 20), (-15, 15)),
    "clavicle": ((-10, 10), (-15, 15), (-10, 30)),
    "upperarm01": ((-70, 60), (-170, 50), (-75, 135)),  # from 45 deg abducted rest
    "lowerarm01": ((-80, 80), (-150, 5), (-5, 5)),  # elbow flexion 150, pronation/supination 80
    "wrist": ((-10, 10), (-70, 80), (-20, 30)),  # flexion 80, extension 70, deviation 20/30
    "upperleg01": ((-45, 45), (-120, 30), (-30, 45)),  # hip flexion 120, extension 30
    "lowerleg01": ((-10, 10), (-5, 150), (-3, 3)),  # knee flexion 135-150
    "foot": ((-25, 25), (-20, 50), (-15, 15)),  # dorsiflexion 20, plantarflexion 50
    "toe": ((-5, 5), (-40, 40), (-5, 5)),
    "metacarpal": ((-5, 5), (-8, 8), (-5, 5)),
    "finger1-1": ((-30, 30), (-30, 50), (-40, 40)),  # thumb CMC
    "finger1-2": ((-10, 10), (-10, 60), (-10, 10)),  # thumb MCP
    "finger1-3": ((-5, 5), (-10, 80), (-5, 5)),  # thumb IP
    "finger-1": ((-10, 10), (-20, 90), (-20, 20)),  # MCP flexion 90, hyperextension 20
    "finger-2": ((-5, 5), (-5, 100), (-5, 5)),  # PIP 100
    "finger-3": ((-5, 5), (-5, 80), (-5, 5)),  # DIP 80
    "eye": ((-5, 5), (-30, 30), (-35, 35)),
}


def range_key(joint_name: str) -> str | None:
    """The RANGES_DEG entry of a joint, or None for joints without a prior (root etc.)."""
    base = joint_name.split(".")[0]
    if base.startswith("spine"):
        return "spine"
    if base.startswith("toe"):
        return "toe"
    if base.startswith("metacarpal"):
        return "metacarpal"
    if base.startswith("finger1-"):
        return base
    if base.startswith("finger"):
        return "finger-" + base.split("-")[1]
    return base if base in RANGES_DEG else None


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """Per joint anatomical frames (J, 3, 3) and ranges (J, 3) radians; inf where free."""

    frames: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def anatomical_limits(
    joint_names: tuple[str, ...], frames: np.ndarray, right_prefix: str = ".R"
) -> JointLimits:
    """Limits for the rig's joints from RANGES_DEG, mirrored for names ending in ``right_prefix``.

    frames: (J, 3, 3) with columns (twist, flex, abduct) built as the table's signs assume.
    """
    n = len(joint_names)
    lower, upper = np.full((n, 3), -np.inf), np.full((n, 3), np.inf)
    for j, name in enumerate(joint_names):
        key = range_key(name)
        if key is None:
            continue
        rng = np.radians(np.asarray(RANGES_DEG[key], dtype=np.float64))  # (3, 2)
        if name.endswith(right_prefix):
            # A mirror image flips rotations about the mirrored twist and abduction axes.
            rng[0], rng[2] = -rng[0, ::-1], -rng[2, ::-1]
        lower[j], upper[j] = rng[:, 0], rng[:, 1]
    return JointLimits(frames=np.asarray(frames, np.float64), lower=lower, upper=upper)


def gaussian_block(limits: JointLimits, joints: np.ndarray) -> PriorBlock:
    """A Gaussian prior over ``joints``: mean 0, sigma (hi - lo) / 4 along each frame axis.

    ``A`` is block diagonal, rows ``diag(1 / sigma) @ frame.T``; joints without limits get
    zero rows (no prior).
    """
    joints = np.asarray(joints, dtype=np.int64)
    n = len(joints)
    A = np.zeros((3 * n, 3 * n))
    for i, j in enumerate(joints):
        span = limits.upper[j] - limits.lower[j]
        inv_sigma = np.where(np.isfinite(span), 4.0 / np.where(np.isfinite(span), span, 1.0), 0.0)
        A[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = inv_sigma[:, None] * limits.frames[j].T
    return PriorBlock(joints=joints, mu=np.zeros(3 * n), A=A)


def segment_frames(heads: np.ndarray, tips: np.ndarray, palmar: np.ndarray) -> np.ndarray:
    """Anatomical frames (J, 3, 3), columns (twist, flex, abduct), from rest geometry.

    heads: (J, 3) rest heads; tips: (J, 3) the point each bone points to (its anatomical
    child); palmar: (J, 3) zero, or the unit palm normal for hand bones, whose flexion axis
    then bends towards the palm. Other bones flex about the model's x axis (left).
    """
    twist = tips - heads
    norm = np.linalg.norm(twist, axis=1, keepdims=True)
    twist = np.where(norm > 1e-9, twist / np.where(norm > 1e-9, norm, 1.0), [0.0, 1.0, 0.0])
    flex = np.zeros_like(twist)
    hand = np.linalg.norm(palmar, axis=1) > 0.5
    flex[hand] = np.cross(twist[hand], palmar[hand])
    flex[~hand] = np.array([1.0, 0.0, 0.0]) - twist[~hand] * twist[~hand, :1]
    bad = np.linalg.norm(flex, axis=1) < 1e-6
    flex[bad] = np.cross(twist[bad], [0.0, 0.0, 1.0])
    flex /= np.linalg.norm(flex, axis=1, keepdims=True)
    abduct = np.cross(twist, flex)
    return np.stack([twist, flex, abduct], axis=2)
