"""Procedural motions for synthetic ground truth: smooth key poses within the joint limits.

Poses are written in each joint's anatomical frame (``model.limit_frames``: twist along the
bone, flexion, abduction; :mod:`monocap.body.prior`), in degrees of the *left-side*
convention; a right-side joint gets twist and abduction mirrored, so one table serves both
sides. Every local angle is clipped to the joint's anatomical range before it becomes an
axis-angle ``theta``, and only joints the fitter can move (``model.joint_groups``) are
posed, so the ground truth is reachable by ``monocap fit``.

Key poses are drawn every ``key_every`` frames and joined by monotone cubic interpolation
(PCHIP), which never overshoots its keys: the interpolated angles stay inside the range the
keys span, hence inside the limits, and velocities are continuous.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from monocap.body.model import BodyModel
from monocap.errors import UsageError

MOTIONS: tuple[str, ...] = ("gesture", "walk", "turn", "face")

# joint-name glob -> ((lo, hi) twist, (lo, hi) flex, (lo, hi) abduct), degrees, left side.
# Ranges to draw gesture key poses from: a comfortable part of each anatomical range.
GESTURE_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "spine0[1-4]": ((-6, 6), (-3, 8), (-4, 4)),
    "neck01": ((-25, 25), (-12, 12), (-8, 8)),
    "head": ((-10, 10), (-10, 10), (-6, 6)),
    "clavicle.?": ((-5, 5), (-8, 8), (-5, 15)),
    "upperarm01.?": ((-30, 30), (-100, 20), (-40, 70)),
    "lowerarm01.?": ((-50, 50), (-120, -5), (0, 0)),
    "wrist.?": ((-5, 5), (-35, 45), (-10, 20)),
    "upperleg01.?": ((-8, 8), (-15, 5), (-6, 6)),
    "lowerleg01.?": ((0, 0), (0, 20), (0, 0)),
    "foot.?": ((-5, 5), (-5, 10), (-5, 5)),
}

# Expression channels a key pose may set, and the largest weight drawn for each.
EXPRESSION_MAX: dict[str, float] = {
    "jawOpen": 0.6,
    "mouthSmileLeft": 0.8,
    "mouthSmileRight": 0.8,
    "browInnerUp": 0.8,
    "browDownLeft": 0.5,
    "browDownRight": 0.5,
    "eyeBlinkLeft": 1.0,
    "eyeBlinkRight": 1.0,
    "mouthPucker": 0.6,
    "cheekPuff": 0.5,
    "eyeWideLeft": 0.6,
    "eyeWideRight": 0.6,
}


@dataclass(frozen=True)
class Motion:
    """A motion: ``theta (F, J, 3)`` axis-angle radians (row 0: the motion's own root turn),
    ``root_yaw (F,)`` radians about the model's vertical axis (added to the view's),
    ``root_offset (F, 3)`` metres in model axes, ``sigma (F, E)`` expression weights."""

    name: str
    theta: np.ndarray
    root_yaw: np.ndarray
    root_offset: np.ndarray
    sigma: np.ndarray

    @property
    def n_frames(self) -> int:
        return self.theta.shape[0]


def posable_joints(model: BodyModel) -> np.ndarray:
    """Joints a fitter can move (body groups and both hands), without the root: ``(n,) int64``."""
    groups = ("torso", "head", "legs", "feet", "arms", "L_hand", "R_hand")
    ids = sorted({j for g in groups for j in model.joint_groups.get(g, ())})
    return np.asarray(ids, dtype=np.int64)


def _mirror(name: str, local: np.ndarray) -> np.ndarray:
    """Left-convention local angles (..., 3) to this joint's side."""
    if name.endswith(".R"):
        return local * np.array([-1.0, 1.0, -1.0])
    return local


def local_to_theta(model: BodyModel, local_deg: np.ndarray) -> np.ndarray:
    """Anatomical local angles ``(F, J, 3)`` degrees (left convention) -> theta ``(F, J, 3)``.

    Mirrors right-side joints, clips to the joint limits and rotates into the model's axes.
    Joints outside :func:`posable_joints` get zero.
    """
    local = np.radians(np.asarray(local_deg, dtype=np.float64))
    out = np.zeros_like(local)
    for j in posable_joints(model):
        name = model.joint_names[j]
        v = _mirror(name, local[:, j])
        v = np.clip(v, model.limit_lower[j], model.limit_upper[j])
        out[:, j] = v @ model.limit_frames[j].T  # theta = frame @ local
    return out


def _keys(n_frames: int, key_every: int) -> np.ndarray:
    n_keys = max(2, int(np.ceil((n_frames - 1) / key_every)) + 1)
    return np.linspace(0.0, n_frames - 1, n_keys)


def smooth_keys(values: np.ndarray, n_frames: int) -> np.ndarray:
    """Key values ``(n_keys, ...)``, evenly spaced over the frames, PCHIP-joined: ``(F, ...)``."""
    if n_frames == 1:
        return np.asarray(values[:1], dtype=np.float64)
    times = np.linspace(0.0, n_frames - 1, len(values))
    return PchipInterpolator(times, values, axis=0)(np.arange(n_frames, dtype=np.float64))


def _matches(name: str, pattern: str) -> bool:
    return fnmatch.fnmatchcase(name, pattern)


def gesture_local(
    model: BodyModel,
    n_frames: int,
    rng: np.random.Generator,
    key_every: int = 20,
    scale: float = 1.0,
) -> np.ndarray:
    """Random arm, hand, torso and head gestures: local angles ``(F, J, 3)`` degrees."""
    n_keys = len(_keys(n_frames, key_every))
    keys = np.zeros((n_keys, model.n_joints, 3))
    for j, name in enumerate(model.joint_names):
        for pattern, rng_deg in GESTURE_DEG.items():
            if _matches(name, pattern):
                lo, hi = np.asarray(rng_deg, dtype=np.float64).T
                keys[:, j] = scale * rng.uniform(lo, hi, size=(n_keys, 3))
    keys += finger_keys(model, n_keys, rng)
    return smooth_keys(keys, n_frames)


def finger_keys(model: BodyModel, n_keys: int, rng: np.random.Generator) -> np.ndarray:
    """Hand shapes per key: a curl per hand (open .. fist) varied per finger, ``(n, J, 3)``."""
    keys = np.zeros((n_keys, model.n_joints, 3))
    flex_max = {"1": 70.0, "2": 90.0, "3": 65.0}  # MCP, PIP, DIP flexion at a full curl
    for side in ("L", "R"):
        curl = rng.uniform(0.0, 1.0, size=n_keys)
        for finger in range(1, 6):
            own = np.clip(curl + rng.uniform(-0.25, 0.25, size=n_keys), 0.0, 1.0)
            for seg in ("1", "2", "3"):
                name = f"finger{finger}-{seg}.{side}"
                if name not in model.joint_names:
                    continue
                j = model.joint_names.index(name)
                gain = 0.5 if finger == 1 else 1.0  # the thumb curls less
                keys[:, j, 1] = gain * own * flex_max[seg]
                if seg == "1" and finger > 1:
                    keys[:, j, 2] = rng.uniform(-8.0, 8.0, size=n_keys)  # spread
    return keys


def walk_local(model: BodyModel, n_frames: int, fps: float, rng: np.random.Generator) -> np.ndarray:
    """A walking cycle in place: legs, counter-swinging arms, a little torso twist."""
    period = rng.uniform(0.9, 1.2) * fps  # frames per gait cycle
    phase = 2 * np.pi * (np.arange(n_frames) / period + rng.uniform())
    local = np.zeros((n_frames, model.n_joints, 3))
    stride = rng.uniform(18.0, 28.0)

    def put(name: str, axis: int, values: np.ndarray) -> None:
        if name in model.joint_names:
            local[:, model.joint_names.index(name), axis] = values

    for side, shift in (("L", 0.0), ("R", np.pi)):
        p = phase + shift
        put(f"upperleg01.{side}", 1, -stride * np.sin(p))  # negative flex: leg forward
        # Knee bends most in swing, i.e. while the hip swings forward.
        put(f"lowerleg01.{side}", 1, 8.0 + 45.0 * np.clip(np.sin(p + 0.6), 0.0, None) ** 2)
        put(f"foot.{side}", 1, 8.0 * np.sin(p + 1.2))
        put(f"upperarm01.{side}", 1, 0.8 * stride * np.sin(p))  # arms swing against legs
        put(f"upperarm01.{side}", 2, -35.0)  # arms nearer the body than the rest pose
        put(f"lowerarm01.{side}", 1, -20.0 - 10.0 * np.sin(p) ** 2)
    for name in ("spine01", "spine02", "spine03", "spine04"):
        put(name, 0, 2.0 * np.sin(phase))
        put(name, 1, 2.0)
    local += finger_keys(model, 1, rng)[0] * 0.4
    return local


def expression_keys(
    model: BodyModel,
    n_frames: int,
    rng: np.random.Generator,
    key_every: int = 15,
    amount: float = 1.0,
) -> np.ndarray:
    """Facial expressions: ``(F, E)`` weights, a random few channels per key pose."""
    n_keys = len(_keys(n_frames, key_every))
    keys = np.zeros((n_keys, model.n_expr))
    names = list(model.expr_names)
    for k in range(n_keys):
        for name, top in EXPRESSION_MAX.items():
            if name in names and rng.random() < 0.35:
                keys[k, names.index(name)] = amount * rng.uniform(0.2, 1.0) * top
    return np.clip(smooth_keys(keys, n_frames), 0.0, 1.0)


def procedural_motion(
    model: BodyModel, name: str, n_frames: int, rng: np.random.Generator, fps: float = 30.0
) -> Motion:
    """One of :data:`MOTIONS`: ``gesture`` (arms, hands, head, expressions), ``walk`` (in
    place), ``turn`` (a slow turn of up to +-70 degrees with gestures), ``face`` (mostly
    expressions and head motion)."""
    if name not in MOTIONS:
        raise UsageError(
            f"unknown motion {name!r}; choose one of {', '.join(MOTIONS)} or give a BVH file"
        )
    if n_frames < 1:
        raise UsageError(f"--frames must be at least 1, not {n_frames}")
    yaw = np.zeros(n_frames)
    offset = np.zeros((n_frames, 3))
    if name == "walk":
        local = walk_local(model, n_frames, fps, rng)
        sigma = expression_keys(model, n_frames, rng, amount=0.3)
        # Vertical bob, twice per cycle, about 2 cm.
        offset[:, 1] = -0.01 * np.cos(4 * np.pi * np.arange(n_frames) / fps)
    elif name == "turn":
        local = gesture_local(model, n_frames, rng, scale=0.6)
        sigma = expression_keys(model, n_frames, rng, amount=0.5)
        span = np.radians(rng.uniform(40.0, 70.0)) * rng.choice([-1.0, 1.0])
        t = np.arange(n_frames) / max(n_frames - 1, 1)
        yaw = span * (0.5 - 0.5 * np.cos(np.pi * t)) - span / 2
    elif name == "face":
        local = gesture_local(model, n_frames, rng, scale=0.25)
        sigma = expression_keys(model, n_frames, rng, key_every=8)
    else:
        local = gesture_local(model, n_frames, rng)
        sigma = expression_keys(model, n_frames, rng)
    return Motion(name, local_to_theta(model, local), yaw, offset, sigma)
