"""Training data of the 2D-to-3D lifter: CMU motion posed through the body model.

Each CMU take becomes the body model's joint rotations by the project's own retarget
(``--source retarget``, the default): :mod:`monocap.mocap.retarget`'s LM, the one that makes
every scored ground truth (``monocap synth --motion``), so the lifter learns the head, torso
and limb conventions it is scored on. The LM costs about 15 ms per frame, so it runs on key
frames (every ``--key-step`` frames and the last): at each key the LM's pose is written as a
local correction of every joint's rotation on top of the chain-following orientation transfer
the LM starts from (:func:`transfer_local`, the frame-vectorised
``monocap.mocap.retarget.initial_theta``); between keys the correction is interpolated along
the geodesic and applied to that frame's own transfer (:func:`interpolate_theta`), so keys are
the LM's poses exactly and the motion between them keeps the capture's 24 fps detail. The
translation likewise: the LM's offset from the CMU hip at the keys, interpolated, on the hip's
own path. One shape per subject is fitted on its first take (as ``tools/retarget_cmu.py``),
used by the LM only. ``--source transfer`` is session 1's quick transfer (:class:`Retargeter`,
CMU world orientations onto differently chosen model joints; the shipped network's data).

The poses are then posed with random body shapes; what is kept per frame are the keypoints
the fitter's 2D terms use: the 18 body keypoints and the 3+3 foot keypoints
(``point_set(model, ("body", "L_foot", "R_foot"))``), in the model's axes (x the subject's
left at rest, y down, z back), metres. Shapes are drawn with adult statures
(``random_shape``: about 1.70 +- 0.10 m).

Glitches of the source (README of the data: joint jumps, a folded spine, lying on the floor:
``monocap.mocap.glitches`` at the full frame rate, plus :func:`good_pieces`' stricter jump)
and key frames the LM misses by more than ``retarget.POOR_FIT_MM`` (the frames up to the
neighbouring keys) cut a take into pieces; pieces shorter than ``MIN_PIECE`` frames are
dropped. The LM's keys are cached per take under ``--cache`` (a killed run resumes).

Output, one ``.npz`` per split (``train``, ``validation``, ``test``) under ``--out``:

| field | shape, dtype | meaning |
|---|---|---|
| ``root`` | (F, 3) float32 | the mid-hip point, metres, model axes |
| ``offsets`` | (F, 24, 3) float16 | keypoints minus ``root``, metres |
| ``starts`` | (C + 1,) int64 | piece c is frames ``starts[c]:starts[c + 1]`` |
| ``clips`` | (C,) str | the CMU take of each piece |
| ``phi`` | (C, S) float32 | the body shape each piece was posed with |

Usage: ``python tools/lifter_data.py DATA_DIR --out build/lifter-data [--shapes 2] [--seed 0]
[--key-step 8] [--cache build/lifter-keys] [--splits train,validation]``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

from monocap.body import (
    BodyModel,
    lbs,
    load_body_model,
    point_set,
    rest_joints,
    rest_vertices,
)
from monocap.body import keypoints as bk
from monocap.io.npz import read_npz, write_json_atomic, write_npz
from monocap.mocap import glitches
from monocap.mocap import retarget as rt
from monocap.mocap.cmu import CMU_JOINTS, CmuClip, clip_names, load_clip
from monocap.mocap.split import Split, split_of

log = logging.getLogger("lifter_data")

# CMU joint -> body model joint (the model joints between mapped ones follow their parent).
JOINT_MAP: dict[str, str] = {
    "hip": "root",
    "abdomen": "spine04",
    "chest": "spine02",
    "neck": "neck01",
    "head": "head",
    "lCollar": "clavicle.L",
    "lShldr": "upperarm01.L",
    "lForeArm": "lowerarm01.L",
    "lHand": "wrist.L",
    "rCollar": "clavicle.R",
    "rShldr": "upperarm01.R",
    "rForeArm": "lowerarm01.R",
    "rHand": "wrist.R",
    "lThigh": "upperleg01.L",
    "lShin": "lowerleg01.L",
    "lFoot": "foot.L",
    "rThigh": "upperleg01.R",
    "rShin": "lowerleg01.R",
    "rFoot": "foot.R",
}
CMU_TO_MODEL = np.diag([1.0, -1.0, -1.0])  # Y up, facing +Z -> y down, z back
GROUPS = ("body", "L_foot", "R_foot")
MIN_PIECE = 16  # frames
MAX_STEP_M = 0.35  # a joint moving more than this in 1/24 s is a capture glitch
MIN_SPINE_M = 0.4  # hip -> head shorter than this: the folded-spine glitch
SHAPE_SD = 1.0  # phi is normalised to unit variance over the model's phenotypes
SHAPE_CLIP = 2.5
# N(0, 1) shapes span statures of 1.15-2.55 m (children to giants): shapes are drawn from it
# and kept with a probability that makes the statures adult, about N(1.70 m, 0.10 m) within
# 1.45-2.00 m (the mean of adult men and women; their spread).
STATURE_MEAN, STATURE_SD, STATURE_RANGE = 1.70, 0.10, (1.45, 2.00)


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions (w, x, y, z): ``(..., 4) -> (..., 3, 3)``."""
    w, x, y, z = np.moveaxis(np.asarray(q, np.float64), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction ``a`` onto ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-9:
        return np.eye(3)
    return lbs.rodrigues((axis / s * np.arctan2(s, c))[None])[0]


class Retargeter:
    """CMU world orientations -> body model theta, for one model (corrections cached)."""

    def __init__(self, model: BodyModel, rest_positions: np.ndarray) -> None:
        self.model = model
        names = list(model.joint_names)
        self.pairs = {names.index(m): CMU_JOINTS.index(c) for c, m in JOINT_MAP.items()}
        rest_b = np.asarray(rest_positions, float) @ CMU_TO_MODEL.T
        rest_m = rest_joints(model, np.zeros(model.n_shape))
        mapped_child: dict[int, int] = {}
        for jm in sorted(self.pairs):
            a = model.parents[jm]
            while a >= 0 and a not in self.pairs:
                a = model.parents[a]
            if a >= 0 and a not in mapped_child:
                mapped_child[a] = jm
        self.correction = {jm: np.eye(3) for jm in self.pairs}
        for jm, child in mapped_child.items():
            d_model = rest_m[child] - rest_m[jm]
            d_cmu = rest_b[self.pairs[child]] - rest_b[self.pairs[jm]]
            if np.linalg.norm(d_model) > 1e-6 and np.linalg.norm(d_cmu) > 1e-9:
                self.correction[jm] = _rotation_between(d_model, d_cmu)

    def theta(self, rotations: np.ndarray, rest_rotations: np.ndarray) -> np.ndarray:
        """theta ``(F, J, 3)`` from CMU world quaternions ``(F, 21, 4)`` and the rest ones."""
        f = len(rotations)
        rel = quat_matrix(rotations) @ np.swapaxes(quat_matrix(rest_rotations), -1, -2)[None]
        c = CMU_TO_MODEL
        n = self.model.n_joints
        glob = np.empty((f, n, 3, 3))
        theta = np.zeros((f, n, 3))
        eye = np.broadcast_to(np.eye(3), (f, 3, 3))
        for j in range(n):  # parents precede children
            p = self.model.parents[j]
            parent = glob[:, p] if p >= 0 else eye
            if j in self.pairs:
                glob[:, j] = c @ rel[:, self.pairs[j]] @ c.T @ self.correction[j]
            else:
                glob[:, j] = parent
            theta[:, j] = lbs.rotation_log(np.swapaxes(parent, -1, -2) @ glob[:, j])
        return theta


def _effective(model: BodyModel, theta: np.ndarray) -> np.ndarray:
    """:func:`monocap.body.effective_pose` over frames: ``(F, J, 3) -> (F, J, 3)``."""
    out = theta.copy()
    for d, s, m in zip(model.coupling_dst, model.coupling_src, model.coupling_matrix, strict=True):
        out[:, d] += theta[:, s] @ m.T
    return out


def pose_points(model: BodyModel, pts, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """The point set's points ``(F, K, 3)`` metres for theta ``(F, J, 3)``, shape phi, t = 0.

    Batched over frames; the same arithmetic as :func:`monocap.body.points_forward`.
    """
    f, n = theta.shape[:2]
    heads = rest_joints(model, phi)
    rot = lbs.rodrigues(_effective(model, theta).reshape(-1, 3)).reshape(f, n, 3, 3)
    glob = np.empty_like(rot)
    w = np.empty((f, n, 3))
    for j in range(n):
        p = model.parents[j]
        if p < 0:
            glob[:, j], w[:, j] = rot[:, j], heads[j]
        else:
            glob[:, j] = glob[:, p] @ rot[:, j]
            w[:, j] = w[:, p] + glob[:, p] @ (heads[j] - heads[p])
    m = pts.m0 + pts.dm_phi @ phi
    b, a = pts.pair_bone, pts.pair_a[:, None]
    c = (glob[:, b] @ (m - a * heads[b])[None, :, :, None])[..., 0] + a * w[:, b]
    gather = pts.gather.toarray()
    return np.einsum("kq,fqa->fka", gather, c)


def stature(model: BodyModel, phi: np.ndarray) -> float:
    """Height (m) of the rest mesh of shape phi (S,): its extent along the vertical axis."""
    v = rest_vertices(model, phi)
    return float(v[:, 1].max() - v[:, 1].min())


def random_shape(model: BodyModel, rng: np.random.Generator) -> np.ndarray:
    """A shape phi (S,) of adult stature (see STATURE_MEAN), by rejection from N(0, 1)."""
    while True:
        phi = np.clip(rng.normal(0, SHAPE_SD, model.n_shape), -SHAPE_CLIP, SHAPE_CLIP)
        h = stature(model, phi)
        if not STATURE_RANGE[0] <= h <= STATURE_RANGE[1]:
            continue
        if rng.random() < np.exp(-0.5 * ((h - STATURE_MEAN) / STATURE_SD) ** 2):
            return phi


def glitch_mask(positions: np.ndarray) -> np.ndarray:
    """``(F,) bool``: the frames of a CMU take ``(F, 21, 3)`` with a folded spine or a joint
    jump (stricter than ``monocap.mocap.glitches``: MIN_SPINE_M, MAX_STEP_M)."""
    f = len(positions)
    bad = np.zeros(f, dtype=bool)
    spine = np.linalg.norm(positions[:, 4] - positions[:, 0], axis=1)
    bad |= spine < MIN_SPINE_M
    if f > 1:
        step = np.linalg.norm(np.diff(positions, axis=0), axis=2).max(axis=1)
        bad[1:] |= step > MAX_STEP_M
    return bad


def good_pieces(positions: np.ndarray) -> list[tuple[int, int]]:
    """Frame ranges ``[a, b)`` of a CMU take ``(F, 21, 3)`` free of :func:`glitch_mask`."""
    return pieces_of(glitch_mask(positions))


def pieces_of(bad: np.ndarray, min_len: int = MIN_PIECE) -> list[tuple[int, int]]:
    """Frame ranges ``[a, b)`` of at least ``min_len`` frames free of ``bad (F,) bool``."""
    pieces, start = [], 0
    for i in range(len(bad) + 1):
        if i == len(bad) or bad[i]:
            if i - start >= min_len:
                pieces.append((start, i))
            start = i + 1
    return pieces


def transfer_local(model: BodyModel, joints: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Local joint rotations ``(F, J, 3, 3)`` giving each of ``joints (O,)`` the world rotation
    ``rotations (F, O, 3, 3)`` (the joints between them following their parent): the LM's
    start, ``monocap.mocap.retarget.initial_theta`` over frames."""
    f, n = len(rotations), model.n_joints
    want = {int(j): o for o, j in enumerate(joints)}
    glob = np.empty((f, n, 3, 3))
    local = np.broadcast_to(np.eye(3), (f, n, 3, 3)).copy()
    for j in range(n):  # parents precede children
        p = model.parents[j]
        if j in want:
            glob[:, j] = rotations[:, want[j]]
            if p >= 0:
                local[:, j] = np.swapaxes(glob[:, p], -1, -2) @ glob[:, j]
            else:
                local[:, j] = glob[:, j]
        else:
            glob[:, j] = glob[:, p] if p >= 0 else np.eye(3)
    return local


def _log(rot: np.ndarray) -> np.ndarray:
    """Axis-angle ``(..., 3)`` of rotation matrices ``(..., 3, 3)``."""
    return lbs.rotation_log(rot.reshape(-1, 3, 3)).reshape(rot.shape[:-1])


def _exp(vec: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of axis-angle vectors ``(..., 3)``."""
    return lbs.rodrigues(vec.reshape(-1, 3)).reshape(*vec.shape, 3)


def key_frames(n: int, step: int) -> np.ndarray:
    """Indices ``(Fk,)`` of the key frames of an ``n``-frame take: every ``step``-th, and the
    last."""
    return np.unique(np.append(np.arange(0, n, max(int(step), 1)), n - 1))


def interpolate_theta(local: np.ndarray, keys: np.ndarray, correction: np.ndarray) -> np.ndarray:
    """theta ``(F, J, 3)``: every frame's transfer ``local (F, J, 3, 3)`` times a per-joint
    correction, ``correction (Fk, J, 3)`` axis-angle at the ``keys (Fk,)`` (increasing, the
    first 0 and the last F - 1) and interpolated along the geodesic between them."""
    f = len(local)
    c = _exp(correction)  # (Fk, J, 3, 3)
    seg = np.clip(np.searchsorted(keys, np.arange(f), side="right") - 1, 0, max(len(keys) - 2, 0))
    if len(keys) == 1:
        return _log(local @ c[0][None])
    k0, k1 = keys[seg], keys[seg + 1]
    u = ((np.arange(f) - k0) / np.maximum(k1 - k0, 1))[:, None, None]
    delta = _log(np.swapaxes(c[:-1], -1, -2) @ c[1:])  # (Fk - 1, J, 3)
    corr = c[seg] @ _exp(u * delta[seg])
    return _log(local @ corr)


def interpolate_rows(keys: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """``values (Fk, D)`` at ``keys (Fk,)`` linearly interpolated to frames ``0..n-1``."""
    return np.stack([np.interp(np.arange(n), keys, v) for v in values.T], axis=-1)


def solve_keys(
    model: BodyModel, prob, targets: list, local: np.ndarray, keys: np.ndarray, phi: np.ndarray
) -> dict[str, np.ndarray]:
    """The retarget LM at the ``keys``: each started from its frame's transfer with the last
    key's correction. Returns ``correction (Fk, J, 3)``, ``trans (Fk, 3)`` (the body's t,
    metres, model axes) and ``error_mm (Fk, 21)`` (``retarget_clip``'s joint error)."""
    n = model.n_joints
    correction = np.zeros((len(keys), n, 3))
    trans = np.zeros((len(keys), 3))
    error = np.full((len(keys), len(CMU_JOINTS)), np.nan)
    last = np.broadcast_to(np.eye(3), (n, 3, 3))
    for i, k in enumerate(keys):
        tg = targets[k]
        theta0 = _log(local[k] @ last)
        start = rt._place(model, prob, theta0, phi, tg)
        params = rt.solve_frame(model, prob, start, tg)
        last = np.swapaxes(local[k], -1, -2) @ _exp(np.asarray(params.theta))
        correction[i] = _log(last)
        trans[i] = params.t
        p = bk.points_forward(model, params, prob.plan.points)[: prob.n_pos]
        error[i, prob.pos_cmu] = 1000.0 * np.linalg.norm(p - tg.positions, axis=-1)
    return {"correction": correction, "trans": trans, "error_mm": error}


LIMBS = [CMU_JOINTS.index(n) for n, (_, w) in rt.POSITIONS.items() if w >= 1.0]


def retarget_take(
    model: BodyModel, clip: CmuClip, phi: np.ndarray, key_step: int, cache: Path | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """theta ``(F, J, 3)``, translation ``(F, 3)`` (model axes, metres) and ``bad (F,) bool``
    of a whole take by the LM at key frames (module docstring); the keys cached in
    ``cache/<take>.npz`` when given."""
    prob = rt.build_problem(model, clip)
    f = len(clip.positions)
    targets = rt.clip_targets(prob, clip, np.arange(f))
    local = transfer_local(model, prob.ori_init, np.stack([t.rotations for t in targets]))
    keys = key_frames(f, key_step)
    path = None if cache is None else Path(cache) / f"{clip.name}-k{key_step}.npz"
    if path is not None and path.is_file():
        solved = read_npz(path)
    else:
        solved = solve_keys(model, prob, targets, local, keys, phi)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_npz(path, solved)
    theta = interpolate_theta(local, keys, solved["correction"])
    hip = clip.positions[:, CMU_JOINTS.index("hip")] @ CMU_TO_MODEL.T
    trans = hip + interpolate_rows(keys, solved["trans"] - hip[keys], f)
    bad = glitches.glitch_flags(clip.positions, clip.rotations) != 0
    bad |= glitch_mask(clip.positions)
    poor = np.flatnonzero(np.nanmax(solved["error_mm"][:, LIMBS], axis=1) > rt.POOR_FIT_MM)
    for i in poor:
        bad[keys[max(i - 1, 0)] : keys[min(i + 1, len(keys) - 1)] + 1] = True
    return theta, trans, bad


def subject_shape(model: BodyModel, clip: CmuClip) -> np.ndarray:
    """The subject's shape ``phi (S,)`` for the LM, fitted on spread frames of ``clip`` as
    ``retarget_clip`` does."""
    prob = rt.build_problem(model, clip)
    n = len(clip.positions)
    pick = np.unique(np.linspace(0, n - 1, min(rt.SHAPE_FRAMES, n)).astype(int))
    return rt.fit_shape(model, prob, rt.clip_targets(prob, clip, pick))


def _transfer_takes(model: BodyModel, data_dir: Path, subject: str):
    """(take, theta, trans, bad) of a subject's takes by session 1's quick transfer."""
    retarget = None
    with np.load(Path(data_dir) / f"{subject}.npz", allow_pickle=False) as d:
        retarget = Retargeter(model, d["rest_positions"])
        names = [str(n) for n in d["clip_names"]]
        cs = d["clip_starts"]
        root_all = d["root"].astype(np.float64)
        pos_all = d["positions"].astype(np.float64)
        rot_all = d["rotations"].astype(np.float64)
        rest_rot = d["rest_rotations"].astype(np.float64)
    for c, name in enumerate(names):
        a, b = int(cs[c]), int(cs[c + 1])
        world = pos_all[a:b] + root_all[a:b, None]
        bad = np.ones(b - a, bool)
        for pa, pb in good_pieces(world):
            bad[pa:pb] = False
        q = rot_all[a:b] / np.linalg.norm(rot_all[a:b], axis=-1, keepdims=True)
        theta = retarget.theta(q, rest_rot)
        trans = (root_all[a:b] - root_all[a]) @ CMU_TO_MODEL.T
        yield name, theta, trans, bad


def _retarget_takes(
    model: BodyModel,
    data_dir: Path,
    subject: str,
    key_step: int,
    cache: Path | None,
    take_stride: int = 1,
):
    """(take, theta, trans, bad) of every ``take_stride``-th take of a subject (its first
    always, whose shape the LM uses) by the LM at key frames."""
    phi = None
    for i, name in enumerate(clip_names(Path(data_dir) / f"{subject}.npz")):
        if i % max(int(take_stride), 1):
            continue
        clip = load_clip(data_dir, name)
        if len(clip.positions) < MIN_PIECE:
            continue
        if phi is None:
            phi = subject_shape(model, clip)
        theta, trans, bad = retarget_take(model, clip, phi, key_step, cache)
        yield name, theta, trans - trans[0], bad


def build_split(
    model: BodyModel,
    data_dir: Path,
    split: Split,
    shapes: int,
    rng: np.random.Generator,
    source: str = "retarget",
    key_step: int = 8,
    cache: Path | None = None,
    take_stride: int = 1,
) -> dict[str, np.ndarray]:
    """All pieces of the split's subjects, each posed with ``shapes`` random shapes."""
    pts = point_set(model, GROUPS)
    body = list(pts.names)
    hips = [body.index("R_hip"), body.index("L_hip")]
    roots, offsets, starts, clips, phis = [], [], [0], [], []
    for path in sorted(Path(data_dir).glob("[0-9][0-9][0-9].npz")):
        subject = path.stem
        if split_of(subject) is not split:
            continue
        if source == "transfer":
            takes = _transfer_takes(model, data_dir, subject)
        else:
            takes = _retarget_takes(model, data_dir, subject, key_step, cache, take_stride)
        for name, theta, trans, bad in takes:
            pieces = pieces_of(bad)
            if not pieces:
                continue
            for _ in range(shapes):
                phi = random_shape(model, rng)
                kp = pose_points(model, pts, theta, phi) + trans[:, None, :]
                for pa, pb in pieces:
                    k = kp[pa:pb]
                    r = k[:, hips].mean(axis=1)
                    roots.append(r.astype(np.float32))
                    offsets.append((k - r[:, None]).astype(np.float16))
                    starts.append(starts[-1] + (pb - pa))
                    clips.append(name)
                    phis.append(phi.astype(np.float32))
        log.info("%s subject %s: %d frames so far", split.value, subject, starts[-1])
    return {
        "root": np.concatenate(roots),
        "offsets": np.concatenate(offsets),
        "starts": np.asarray(starts, np.int64),
        "clips": np.asarray(clips),
        "phi": np.stack(phis),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data_dir", type=Path)
    ap.add_argument("--out", type=Path, default=Path("build/lifter-data"))
    ap.add_argument("--shapes", type=int, default=2, help="random shapes per take (train)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--splits", default="train,validation,test")
    ap.add_argument("--source", choices=("retarget", "transfer"), default="retarget")
    ap.add_argument("--key-step", type=int, default=8, help="frames between the LM's keys")
    ap.add_argument("--cache", type=Path, default=None, help="folder for the LM's keys")
    ap.add_argument(
        "--take-stride", type=int, default=1, help="every N-th take of a TRAIN subject (retarget)"
    )
    args = ap.parse_args(argv)
    if args.key_step < 1:
        print("lifter_data: --key-step must be at least 1", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    model = load_body_model()
    args.out.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(args.splits.split(",")):
        split = Split(name)
        t0 = time.time()
        rng = np.random.default_rng([args.seed, i])
        train = split is Split.TRAIN
        arrays = build_split(
            model,
            args.data_dir,
            split,
            args.shapes if train else 1,
            rng,
            args.source,
            args.key_step,
            args.cache,
            args.take_stride if train else 1,
        )
        np.savez(args.out / f"{name}.npz", **arrays)
        info = {
            "command": "python tools/lifter_data.py "
            + " ".join(argv if argv is not None else sys.argv[1:]),
            "split": name,
            "source": args.source,
            "key_step": args.key_step,
            "take_stride": args.take_stride if train else 1,
            "shapes": args.shapes if train else 1,
            "seed": args.seed,
            "frames": len(arrays["root"]),
            "pieces": len(arrays["clips"]),
        }
        write_json_atomic(args.out / f"{name}.json", info)
        log.info("%s: %d frames in %.0f s", name, len(arrays["root"]), time.time() - t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
