"""CMU clips retargeted onto the body model: per-frame joint rotations, root translation, and
one shape per subject, fitted with the fitter's LM to the 3D joint positions and orientations.

Axes: the CMU world (Y up, subject facing +Z at rest) enters the model's axes through
:data:`CMU_TO_MODEL` (x = CMU X, y = -Y, z = -Z), so ``y`` points down, the floor is near
``y = 0`` and a zero root rotation faces -z (the camera, in the model's convention).

Per frame the initial pose gives each matched model bone the CMU joint's world rotation
relative to its rest pose, corrected by the rotation that turns the model's rest bone onto
the CMU's (the CMU rest pose is a T-pose, the model's has the arms down and the elbows bent;
as ``monocap.evaluate.bvh`` does for BVH). Then a Levenberg-Marquardt
(:func:`solve_frame`) refines the body joints and the root translation on two kinds of
residuals, both with the body model's analytic keypoint Jacobian
(:func:`monocap.body.points_and_jacobian`):

- positions: matched model joint heads against the CMU joint positions (:data:`POSITIONS`);
- orientations: three points 10 cm along the axes of each matched model bone, relative to the
  bone's head, against the same points turned by the CMU target rotation (:data:`ORIENTATIONS`).

Frames are solved in order, each warm-started from the previous one. The shape comes first:
poses on a few spread frames, then the shape and the translations by linear least squares
(points are linear in phi and t at fixed rotations), twice.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from monocap.body import (
    BodyModel,
    BodyParams,
    ParamLayout,
    joint_point_set,
    lbs,
    points_and_jacobian,
    rest_joints,
)
from monocap.body import keypoints as bk
from monocap.mocap import glitches
from monocap.mocap.clipfile import RetargetedClip, load_retargeted, save_retargeted
from monocap.mocap.cmu import CMU_JOINTS, CmuClip

log = logging.getLogger(__name__)

__all__ = ["RetargetedClip", "load_retargeted", "retarget_clip", "save_retargeted"]

CMU_TO_MODEL = np.diag([1.0, -1.0, -1.0])

# CMU joint -> (model joint whose head matches its position, weight). The torso joints of the
# two skeletons sit at different heights (the CMU neck is 5 cm nearer the shoulders, its hip
# 3 cm below the hip joints), so they weigh less than the limb joints. lButtock / rButtock
# are rigid offsets of the hip with no model counterpart: no position match, NaN error.
POSITIONS: dict[str, tuple[str, float]] = {
    "hip": ("root", 0.3),
    "abdomen": ("spine02", 0.3),
    "chest": ("spine01", 0.3),
    "neck": ("neck01", 0.5),
    "head": ("head", 0.5),
    "lCollar": ("clavicle.L", 0.3),
    "lShldr": ("upperarm01.L", 1.0),
    "lForeArm": ("lowerarm01.L", 1.0),
    "lHand": ("wrist.L", 1.0),
    "rCollar": ("clavicle.R", 0.3),
    "rShldr": ("upperarm01.R", 1.0),
    "rForeArm": ("lowerarm01.R", 1.0),
    "rHand": ("wrist.R", 1.0),
    "lThigh": ("upperleg01.L", 1.0),
    "lShin": ("lowerleg01.L", 1.0),
    "lFoot": ("foot.L", 1.0),
    "rThigh": ("upperleg01.R", 1.0),
    "rShin": ("lowerleg01.R", 1.0),
    "rFoot": ("foot.R", 1.0),
}

# CMU joint -> (free model joint it initialises, model bone carrying the orientation points
# (the segment's last twist bone), model rest bone (from, to) matched to the CMU bone, weight).
# The CMU bone runs from the joint to its child, or to its tip (limb_lengths) for the hands,
# feet and head; ``None`` keeps the rest poses' own alignment (the head: both look ahead).
ORIENTATIONS: dict[str, tuple[str, str, tuple[str, str] | None, float]] = {
    "hip": ("root", "root", ("root", "spine02"), 1.0),
    "abdomen": ("spine02", "spine02", ("spine02", "spine01"), 0.5),
    "chest": ("spine01", "spine01", ("spine01", "neck01"), 0.5),
    "neck": ("neck01", "neck01", ("neck01", "head"), 0.5),
    "head": ("head", "head", None, 1.0),
    "lCollar": ("clavicle.L", "clavicle.L", ("clavicle.L", "upperarm01.L"), 0.3),
    "lShldr": ("upperarm01.L", "upperarm02.L", ("upperarm01.L", "lowerarm01.L"), 1.0),
    "lForeArm": ("lowerarm01.L", "lowerarm02.L", ("lowerarm01.L", "wrist.L"), 1.0),
    "lHand": ("wrist.L", "wrist.L", ("wrist.L", "finger3-1.L"), 0.5),
    "rCollar": ("clavicle.R", "clavicle.R", ("clavicle.R", "upperarm01.R"), 0.3),
    "rShldr": ("upperarm01.R", "upperarm02.R", ("upperarm01.R", "lowerarm01.R"), 1.0),
    "rForeArm": ("lowerarm01.R", "lowerarm02.R", ("lowerarm01.R", "wrist.R"), 1.0),
    "rHand": ("wrist.R", "wrist.R", ("wrist.R", "finger3-1.R"), 0.5),
    "lThigh": ("upperleg01.L", "upperleg02.L", ("upperleg01.L", "lowerleg01.L"), 1.0),
    "lShin": ("lowerleg01.L", "lowerleg02.L", ("lowerleg01.L", "foot.L"), 1.0),
    "lFoot": ("foot.L", "foot.L", ("foot.L", "toe3-1.L"), 1.0),
    "rThigh": ("upperleg01.R", "upperleg02.R", ("upperleg01.R", "lowerleg01.R"), 1.0),
    "rShin": ("lowerleg01.R", "lowerleg02.R", ("lowerleg01.R", "foot.R"), 1.0),
    "rFoot": ("foot.R", "foot.R", ("foot.R", "toe3-1.R"), 1.0),
}
# The CMU bone's far end for the joints whose bone ends at a tip rather than a child.
_TIPS = ("head", "lHand", "rHand", "lFoot", "rFoot")
_CHILD = {"hip": "abdomen", "abdomen": "chest", "chest": "neck", "neck": "head"} | {
    f"{s}{a}": f"{s}{b}"
    for s in "lr"
    for a, b in (
        ("Collar", "Shldr"),
        ("Shldr", "ForeArm"),
        ("ForeArm", "Hand"),
        ("Thigh", "Shin"),
        ("Shin", "Foot"),
    )
}

AXIS_M = 0.1  # length of the orientation points' arms: 1 radian off weighs as 10 cm
SHAPE_COMPONENTS = 10  # the default model's later components carry almost no variance
SHAPE_FRAMES = 12
SHAPE_DAMPING = 0.05  # ridge on phi, metres per unit phi: keeps unobserved directions at 0
POOR_FIT_MM = 80.0  # a limb joint further off than this flags the frame (glitches.POOR_FIT)
MAX_ITER = 4
LM_DAMPING = 1e-3  # initial, relative to the normal matrix's diagonal
LM_FTOL = 1e-3


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)`` (w, x, y, z)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation ``(3, 3)`` taking direction ``a (3,)`` onto ``b (3,)``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-9:
        return np.eye(3)  # parallel in practice; the rest poses never point bones opposite
    return lbs.rodrigues((axis / s * np.arctan2(s, c))[None])[0]


@dataclass(frozen=True)
class _Problem:
    """The fixed parts of one model's retargeting problem (see :func:`build_problem`)."""

    layout: ParamLayout
    plan: bk.JacobianPlan
    pos_cmu: np.ndarray  # (P,) CMU joints with a position match
    pos_weight: np.ndarray  # (P,)
    ori_cmu: np.ndarray  # (O,) CMU joints with an orientation match
    ori_init: np.ndarray  # (O,) model joint each one initialises
    ori_weight: np.ndarray  # (O,)
    correction: np.ndarray  # (O, 3, 3) model rest bone -> CMU rest bone, model axes
    n_pos: int
    axes: np.ndarray  # (3, 3) rows: the orientation points' rest offsets


def build_problem(model: BodyModel, clip: CmuClip) -> _Problem:
    """Point sets, layout and rest-pose corrections for retargeting ``clip``'s skeleton."""
    cmu = {n: i for i, n in enumerate(CMU_JOINTS)}
    pos_names = list(POSITIONS)
    ori_names = list(ORIENTATIONS)
    pos_joints = [model.joint(POSITIONS[n][0]) for n in pos_names]
    carriers = [model.joint(ORIENTATIONS[n][1]) for n in ori_names]
    # Points: the position matches, then per orientation: the carrier's head, three arms.
    axes = AXIS_M * np.eye(3)
    joints = list(pos_joints)
    offsets = [np.zeros(3)] * len(pos_joints)
    for c in carriers:
        joints += [c] * 4
        offsets += [np.zeros(3), *axes]
    pts = joint_point_set(model, joints, np.asarray(offsets))
    free = [
        j for g in ("root", "torso", "head", "legs", "feet", "arms") for j in model.joint_groups[g]
    ]
    free = [j for j in free if not model.joint_names[j].startswith("toe")]  # CMU has no toes
    layout = ParamLayout(tuple(dict.fromkeys(free)), True, 0, 0)
    plan = bk.JacobianPlan.build(model, pts, layout)
    # Rest bones of both skeletons, model axes.
    rest_c = clip.rest_positions @ CMU_TO_MODEL.T
    rest_rot = quaternion_matrices(clip.rest_rotations)
    rest_m = rest_joints(model, np.zeros(model.n_shape))
    corrections = []
    for n in ori_names:
        pair = ORIENTATIONS[n][2]
        if pair is None:
            corrections.append(np.eye(3))
            continue
        i = cmu[n]
        if n in _TIPS:
            tip = clip.rest_positions[i] + rest_rot[i] @ np.array([clip.limb_lengths[i], 0, 0])
            d_cmu = CMU_TO_MODEL @ tip - rest_c[i]
        else:
            d_cmu = rest_c[cmu[_CHILD[n]]] - rest_c[i]
        d_model = rest_m[model.joint(pair[1])] - rest_m[model.joint(pair[0])]
        corrections.append(_rotation_between(d_model, d_cmu))
    return _Problem(
        layout=layout,
        plan=plan,
        pos_cmu=np.array([cmu[n] for n in pos_names]),
        pos_weight=np.array([POSITIONS[n][1] for n in pos_names]),
        ori_cmu=np.array([cmu[n] for n in ori_names]),
        ori_init=np.array([model.joint(ORIENTATIONS[n][0]) for n in ori_names]),
        ori_weight=np.array([ORIENTATIONS[n][3] for n in ori_names]),
        correction=np.asarray(corrections),
        n_pos=len(pos_joints),
        axes=axes,
    )


@dataclass(frozen=True)
class _Targets:
    """One frame's targets in model axes: positions ``(P, 3)`` metres and the orientation
    points' offsets from their bone heads ``(O, 3, 3)`` metres."""

    positions: np.ndarray
    arms: np.ndarray
    rotations: np.ndarray  # (O, 3, 3) target world rotations of the carrier bones


def clip_targets(prob: _Problem, clip: CmuClip, frames: np.ndarray) -> list[_Targets]:
    """The targets of the selected ``frames (F,)`` of ``clip``."""
    c = CMU_TO_MODEL
    pos = clip.positions[frames] @ c.T  # (F, 21, 3)
    rot = quaternion_matrices(clip.rotations[frames][:, prob.ori_cmu])  # (F, O, 3, 3)
    rest = quaternion_matrices(clip.rest_rotations[prob.ori_cmu])  # (O, 3, 3)
    # Bone rotation relative to rest, world axes: R(t) R_rest^T; into model axes: C . C^T.
    rel = c @ rot @ np.swapaxes(rest, -1, -2) @ c.T
    target = rel @ prob.correction  # (F, O, 3, 3)
    arms = np.einsum("foab,kb->foka", target, prob.axes)
    return [_Targets(pos[f, prob.pos_cmu], arms[f], target[f]) for f in range(len(frames))]


def initial_theta(model: BodyModel, prob: _Problem, tg: _Targets) -> np.ndarray:
    """A pose ``(J, 3)`` giving each initialised joint its target world rotation (the rest of
    the chain following its parent), as monocap.evaluate.bvh does for BVH."""
    n = model.n_joints
    glob = np.tile(np.eye(3), (n, 1, 1))
    want = dict(zip(prob.ori_init.tolist(), tg.rotations, strict=True))
    theta = np.zeros((n, 3))
    for j in range(n):  # parents precede children
        p = model.parents[j]
        parent = glob[p] if p >= 0 else np.eye(3)
        if j in want:
            glob[j] = want[j]
            theta[j] = lbs.rotation_log((parent.T @ want[j])[None])[0]
        else:
            glob[j] = parent
    return theta


def _residuals(
    model: BodyModel, prob: _Problem, params: BodyParams, tg: _Targets
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stacked residuals ``(R,)``, their Jacobian ``(R, N)`` and the posed points ``(K, 3)``."""
    p, jac = points_and_jacobian(model, params, prob.plan)
    n_p = prob.n_pos
    w_p = prob.pos_weight[:, None]
    r_pos = w_p * (p[:n_p] - tg.positions)
    j_pos = w_p[:, :, None] * jac[:n_p]
    quads = p[n_p:].reshape(-1, 4, 3)
    jq = jac[n_p:].reshape(len(quads), 4, 3, -1)
    w_o = prob.ori_weight[:, None, None]
    r_ori = w_o * (quads[:, 1:] - quads[:, :1] - tg.arms)
    j_ori = w_o[..., None] * (jq[:, 1:] - jq[:, :1])
    r = np.concatenate([r_pos.reshape(-1), r_ori.reshape(-1)])
    j = np.concatenate([j_pos.reshape(len(r_pos) * 3, -1), j_ori.reshape(r_ori.size, -1)])
    return r, j, p[:n_p]


def solve_frame(
    model: BodyModel, prob: _Problem, start: BodyParams, tg: _Targets, max_iter: int = MAX_ITER
) -> BodyParams:
    """Levenberg-Marquardt over the body joints and the root translation from ``start``.

    A small LM of our own rather than scipy's: warm-started from the previous frame, one or
    two damped Gauss-Newton steps converge (the cost then changes by under 0.1 %), where
    MINPACK's first steps are rejected and trf's SVD costs more than the model; this keeps a
    frame near 5 ms on one core.
    """
    lay = prob.layout
    x = lay.pack(start)
    r, jac, _ = _residuals(model, prob, lay.unpack(x, start), tg)
    cost = float(r @ r)
    lam = LM_DAMPING
    for _ in range(max_iter):
        h = jac.T @ jac
        g = jac.T @ r
        dx = np.linalg.solve(h + lam * np.diag(np.diag(h) + 1e-9), -g)
        r_new, j_new, _ = _residuals(model, prob, lay.unpack(x + dx, start), tg)
        c_new = float(r_new @ r_new)
        if c_new < cost:
            done = cost - c_new < LM_FTOL * cost
            x, r, jac, cost = x + dx, r_new, j_new, c_new
            lam = max(lam / 4.0, 1e-7)
            if done:
                break
        else:
            lam *= 8.0
    return lay.unpack(x, start)


def _place(model: BodyModel, prob: _Problem, theta: np.ndarray, phi: np.ndarray, tg: _Targets):
    """Params with ``theta`` and the translation that puts the matched points' weighted
    centroid on the targets' (the rotations alone fix everything else)."""
    params = BodyParams(theta, np.zeros(3), phi, np.zeros(model.n_expr))
    p = bk.points_forward(model, params, prob.plan.points)[: prob.n_pos]
    w = prob.pos_weight[:, None]
    shift = np.sum(w * (tg.positions - p), axis=0) / np.sum(w)
    return params.replace(t=shift)


def fit_shape(
    model: BodyModel, prob: _Problem, targets: list[_Targets], rounds: int = 2
) -> np.ndarray:
    """A shape ``phi (S,)`` for the skeleton of ``targets`` (a few spread frames): poses by LM,
    then phi and every frame's translation by one linear least-squares solve, ``rounds``
    times. Only the first :data:`SHAPE_COMPONENTS` components move."""
    n_s = min(SHAPE_COMPONENTS, model.n_shape)
    phi = np.zeros(model.n_shape)
    lay_s = ParamLayout((), True, n_s, 0)
    plan_s = bk.JacobianPlan.build(model, prob.plan.points, lay_s)
    poses = []
    for tg in targets:
        poses.append(
            solve_frame(
                model, prob, _place(model, prob, initial_theta(model, prob, tg), phi, tg), tg
            )
        )
    for _ in range(rounds):
        n_f = len(targets)
        rows, rhs = [], []
        for f, (tg, pr) in enumerate(zip(targets, poses, strict=True)):
            pr = pr.replace(phi=phi)
            p, jac = points_and_jacobian(model, pr, plan_s)
            w = prob.pos_weight[:, None, None]
            j = w * jac[: prob.n_pos]  # (P, 3, 3 + n_s): d/dt then d/dphi
            block = np.zeros((prob.n_pos, 3, 3 * n_f + n_s))
            block[:, :, 3 * f : 3 * f + 3] = j[:, :, :3]
            block[:, :, 3 * n_f :] = j[:, :, 3:]
            # Linear: p(t + dt, phi + dphi) = p + J [dt, dphi], so solve for the targets.
            res = w[:, :, 0] * (tg.positions - p[: prob.n_pos])
            rows.append(block.reshape(-1, 3 * n_f + n_s))
            rhs.append(res.reshape(-1))
        ridge = np.zeros((n_s, 3 * n_f + n_s))
        ridge[:, 3 * n_f :] = SHAPE_DAMPING * np.eye(n_s)
        a = np.concatenate([*rows, ridge])
        b = np.concatenate([*rhs, -SHAPE_DAMPING * phi[:n_s]])
        step = np.linalg.lstsq(a, b, rcond=None)[0]
        phi = phi.copy()
        phi[:n_s] += step[3 * n_f :]
        poses = [
            solve_frame(model, prob, pr.replace(phi=phi, t=pr.t + step[3 * f : 3 * f + 3]), tg)
            for f, (tg, pr) in enumerate(zip(targets, poses, strict=True))
        ]
    return phi


def retarget_clip(
    model: BodyModel,
    clip: CmuClip,
    phi: np.ndarray | None = None,
    step: int = 1,
    model_name: str = "default",
) -> RetargetedClip:
    """Retarget every ``step``-th frame of ``clip`` (see the module docstring). ``phi (S,)``
    the subject's shape if already known (one per subject), else fitted on this clip."""
    prob = build_problem(model, clip)
    frames = np.arange(0, len(clip.positions), max(int(step), 1))
    targets = clip_targets(prob, clip, frames)
    if phi is None:
        pick = np.unique(
            np.linspace(0, len(frames) - 1, min(SHAPE_FRAMES, len(frames))).astype(int)
        )
        phi = fit_shape(model, prob, [targets[i] for i in pick])
    phi = np.asarray(phi, dtype=np.float64)
    theta = np.zeros((len(frames), model.n_joints, 3))
    trans = np.zeros((len(frames), 3))
    error = np.full((len(frames), len(CMU_JOINTS)), np.nan)
    prev: BodyParams | None = None
    for i, tg in enumerate(targets):
        # Warm start from the previous frame unless the clip jumped (a glitch, a cut).
        if prev is None or _far(targets[i - 1], tg):
            start = _place(model, prob, initial_theta(model, prob, tg), phi, tg)
        else:
            start = prev
        params = solve_frame(model, prob, start, tg)
        prev = params
        theta[i], trans[i] = params.theta, params.t
        p = bk.points_forward(model, params, prob.plan.points)[: prob.n_pos]
        error[i, prob.pos_cmu] = 1000.0 * np.linalg.norm(p - tg.positions, axis=-1)
    flags = clip_flags(clip, frames, error)
    return RetargetedClip(
        name=clip.name,
        subject=clip.subject,
        model=model_name,
        theta=theta,
        trans=trans,
        phi=phi,
        fps=clip.fps / max(int(step), 1),
        frames=frames,
        joint_error_mm=error,
        flags=flags,
    )


def clip_flags(clip: CmuClip, frames: np.ndarray, error_mm: np.ndarray) -> np.ndarray:
    """Glitch bits ``(F,) uint8`` of the stored ``frames`` of ``clip``: the data's glitches
    found at the full frame rate (a step of several frames is no glitch when it turns a
    foot 45 degrees), then :data:`glitches.POOR_FIT` from the fit's ``error_mm (F, 21)``."""
    flags = glitches.glitch_flags(clip.positions, clip.rotations)[frames]
    limbs = [CMU_JOINTS.index(n) for n in POSITIONS if POSITIONS[n][1] >= 1.0]
    flags[np.nanmax(error_mm[:, limbs], axis=1) > POOR_FIT_MM] |= glitches.POOR_FIT
    return flags


def _far(a: _Targets, b: _Targets, metres: float = 0.3) -> bool:
    """Whether the matched joints moved so far between two frames that the previous pose is
    no better a start than the clip's own rotations."""
    return bool(np.abs(a.positions - b.positions).max() > metres)
