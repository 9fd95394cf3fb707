"""Write a CMU take (``/work/shared/data/cmu-mocap`` layout) as a BVH file for ``monocap synth``.

A stopgap until ``monocap synth --motion FILE.npz`` renders retargeted clips: the BVH route
(:mod:`monocap.evaluate.bvh`) already retargets CMU-style joint names. Each joint's BVH global
rotation is its rotation from the bind pose, ``q(t) conj(q_rest)`` in world axes (the BVH
rest pose has identity orientations and world-axis offsets), and its local channel is that
relative to its parent's, as Z X Y Euler angles in degrees. Joint names are the cgspeed BVH
names the default joint map of ``monocap synth`` knows.

    python tools/cmu_bvh.py DATA_DIR 117_01 OUT.bvh [--start 0 --frames 120]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from monocap.mocap.cmu import CMU_JOINTS, CMU_PARENTS, load_clip

NAMES = {
    "hip": "Hips",
    "abdomen": "Spine",
    "chest": "Spine1",
    "neck": "Neck",
    "head": "Head",
    "lCollar": "LeftShoulder",
    "lShldr": "LeftArm",
    "lForeArm": "LeftForeArm",
    "lHand": "LeftHand",
    "rCollar": "RightShoulder",
    "rShldr": "RightArm",
    "rForeArm": "RightForeArm",
    "rHand": "RightHand",
    "lButtock": "LHipJoint",
    "lThigh": "LeftUpLeg",
    "lShin": "LeftLeg",
    "lFoot": "LeftFoot",
    "rButtock": "RHipJoint",
    "rThigh": "RightUpLeg",
    "rShin": "RightLeg",
    "rFoot": "RightFoot",
}


def _quat(wxyz: np.ndarray) -> Rotation:
    q = np.asarray(wxyz, np.float64)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])


def bvh_text(clip, start: int, n: int) -> str:
    """BVH text of frames ``start:start+n`` of a :class:`monocap.mocap.cmu.CmuClip`."""
    names = list(CMU_JOINTS)
    parents = np.asarray(CMU_PARENTS)
    rest = np.asarray(clip.rest_positions, np.float64)
    sl = slice(start, start + n)
    rot = np.asarray(clip.rotations, np.float64)[sl]
    root = np.asarray(clip.positions, np.float64)[sl, 0]
    f = rot.shape[0]
    rest_rot = _quat(np.asarray(clip.rest_rotations, np.float64))
    glob = [(_quat(rot[:, j]) * rest_rot[j].inv()) for j in range(len(names))]
    children = {j: [c for c in range(len(names)) if parents[c] == j] for j in range(len(names))}
    lines = ["HIERARCHY"]
    order: list[int] = []

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        off = rest[j] - (rest[parents[j]] if parents[j] >= 0 else 0.0)
        head = "ROOT" if parents[j] < 0 else "JOINT"
        lines.append(f"{pad}{head} {NAMES[names[j]]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = "Zrotation Xrotation Yrotation"
        if parents[j] < 0:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {chans}")
        else:
            lines.append(f"{pad}  CHANNELS 3 {chans}")
        order.append(j)
        if children[j]:
            for c in children[j]:
                emit(c, depth + 1)
        else:
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET 0.000000 0.050000 0.000000")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    emit(int(np.flatnonzero(parents < 0)[0]), 0)
    cols = []
    for j in order:
        p = parents[j]
        local = glob[j] if p < 0 else glob[p].inv() * glob[j]
        eul = local.as_euler("ZXY", degrees=True)  # intrinsic, composed in listed order
        if p < 0:
            cols.append(root)
        cols.append(eul)
    values = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {f}", f"Frame Time: {1.0 / float(clip.fps):.8f}"]
    lines += [" ".join(f"{v:.5f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data_dir", type=Path)
    ap.add_argument("clip")
    ap.add_argument("out", type=Path)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--frames", type=int, default=120)
    a = ap.parse_args()
    clip = load_clip(a.data_dir, a.clip)
    a.out.write_text(bvh_text(clip, a.start, a.frames))


if __name__ == "__main__":
    main()
