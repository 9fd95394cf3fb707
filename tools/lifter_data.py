"""Training data of the 2D-to-3D lifter: CMU motion posed through the body model.

Each CMU take is turned into the body model's joint rotations by transferring the CMU world
orientations joint by joint (as :func:`monocap.evaluate.bvh.retarget` does for BVH files: each
mapped model joint takes the CMU joint's rotation from its rest pose, corrected by the rotation
between the two skeletons' rest bone directions), then posed with random body shapes. What is
kept per frame are the keypoints the fitter's 2D terms use: the 18 body keypoints and the 3+3
foot keypoints (``point_set(model, ("body", "L_foot", "R_foot"))``), in the model's axes
(x the subject's left at rest, y down, z back), metres.

Shapes are drawn with adult statures (``random_shape``: about 1.70 +- 0.10 m).
Glitches of the source (README of the data: joint jumps, a folded spine) cut a take into
pieces at the bad frames; pieces shorter than ``MIN_PIECE`` frames are dropped.

Output, one ``.npz`` per split (``train``, ``validation``, ``test``) under ``--out``:

| field | shape, dtype | meaning |
|---|---|---|
| ``root`` | (F, 3) float32 | the mid-hip point, metres, model axes |
| ``offsets`` | (F, 24, 3) float16 | keypoints minus ``root``, metres |
| ``starts`` | (C + 1,) int64 | piece c is frames ``starts[c]:starts[c + 1]`` |
| ``clips`` | (C,) str | the CMU take of each piece |
| ``phi`` | (C, S) float32 | the body shape each piece was posed with |

Usage: ``python tools/lifter_data.py DATA_DIR --out build/lifter-data [--shapes 2] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

from monocap.body import BodyModel, lbs, load_body_model, point_set, rest_joints, rest_vertices
from monocap.mocap.cmu import CMU_JOINTS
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


def good_pieces(positions: np.ndarray) -> list[tuple[int, int]]:
    """Frame ranges ``[a, b)`` of a CMU take ``(F, 21, 3)`` free of the known glitches."""
    f = len(positions)
    bad = np.zeros(f, dtype=bool)
    spine = np.linalg.norm(positions[:, 4] - positions[:, 0], axis=1)
    bad |= spine < MIN_SPINE_M
    if f > 1:
        step = np.linalg.norm(np.diff(positions, axis=0), axis=2).max(axis=1)
        jump = step > MAX_STEP_M
        bad[1:] |= jump
    pieces, start = [], 0
    for i in range(f + 1):
        if i == f or bad[i]:
            if i - start >= MIN_PIECE:
                pieces.append((start, i))
            start = i + 1
    return pieces


def build_split(
    model: BodyModel, data_dir: Path, split: Split, shapes: int, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """All pieces of the split's subjects, each posed with ``shapes`` random shapes."""
    pts = point_set(model, GROUPS)
    body = list(pts.names)
    hips = [body.index("R_hip"), body.index("L_hip")]
    roots, offsets, starts, clips, phis = [], [], [0], [], []
    files = sorted(Path(data_dir).glob("*.npz"))
    retarget = None
    for path in files:
        subject = path.stem
        if split_of(subject) is not split:
            continue
        with np.load(path, allow_pickle=False) as d:
            if retarget is None:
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
            pieces = good_pieces(world)
            if not pieces:
                continue
            q = rot_all[a:b] / np.linalg.norm(rot_all[a:b], axis=-1, keepdims=True)
            theta = retarget.theta(q, rest_rot)
            trans = (root_all[a:b] - root_all[a]) @ CMU_TO_MODEL.T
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
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    model = load_body_model()
    args.out.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(args.splits.split(",")):
        split = Split(name)
        t0 = time.time()
        rng = np.random.default_rng([args.seed, i])
        shapes = args.shapes if split is Split.TRAIN else 1
        arrays = build_split(model, args.data_dir, split, shapes, rng)
        np.savez(args.out / f"{name}.npz", **arrays)
        log.info("%s: %d frames in %.0f s", name, len(arrays["root"]), time.time() - t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
