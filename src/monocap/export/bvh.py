"""BVH: the model's skeleton with the fitted shape's offsets and per-frame rotations.

Layout: the rest pose is the model's rest pose with every rotation zero (its bones as the
shape puts them), Y-up metres, subject facing +Z (see :mod:`monocap.export.rig`). The root
has six channels (absolute position in metres, then rotation), every other joint three;
rotations are Euler angles in degrees in ``Zrotation Xrotation Yrotation`` order, i.e. the
local rotation is ``Rz @ Rx @ Ry``, the order most importers (Blender, MotionBuilder) read.
Fingers, toes and eyes are included; leaves get an ``End Site`` half their bone long.

The model's root shares its head with its three children (pelvis.L, pelvis.R, spine05), and
importers that draw a bone from a joint to its children's heads (Blender) would make it a
zero-length bone and warn. So the file's root joint sits ``ROOT_STUB`` below the model's
root in the rest pose, its children are offset by ``-ROOT_STUB`` and its position channels
carry the stub's posed place: the root bone then runs from there up to the model's root
(its tail), and forward kinematics of every other joint are unchanged.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from monocap.export.rig import RigMotion

# The root bone's rest vector from its head to the model's root: 10 cm up (Y-up metres).
ROOT_STUB = np.array([0.0, 0.1, 0.0])
EULER_ORDER = "ZXY"  # intrinsic: R = Rz(a) Rx(b) Ry(c), written in this order
_CHANNELS = " ".join(f"{a}rotation" for a in EULER_ORDER)


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def hierarchy_lines(motion: RigMotion) -> list[str]:
    """The ``HIERARCHY`` section: joints in the model's order (parents first)."""
    kids = motion.children
    lines = ["HIERARCHY"]
    roots = [j for j, p in enumerate(motion.parents) if p < 0]
    if len(roots) != 1:
        raise ValueError(f"BVH needs one root joint, the skeleton has {len(roots)}")

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        if motion.parents[j] < 0:
            # The root's offset is zero: its position channels are absolute, which every
            # importer reads the same way whether or not it adds the offset.
            lines.append(f"ROOT {motion.names[j]}")
            lines.extend(
                [
                    f"{pad}{{",
                    f"{pad}  OFFSET 0.000000 0.000000 0.000000",
                    f"{pad}  CHANNELS 6 Xposition Yposition Zposition {_CHANNELS}",
                ]
            )
        else:
            offset = motion.offsets[j]
            if motion.parents[int(motion.parents[j])] < 0:
                offset = offset + ROOT_STUB  # a child of the root: from the stub's head
            lines.append(f"{pad}JOINT {motion.names[j]}")
            lines.extend(
                [
                    f"{pad}{{",
                    f"{pad}  OFFSET {_fmt(offset)}",
                    f"{pad}  CHANNELS 3 {_CHANNELS}",
                ]
            )
        for c in kids[j]:
            emit(c, depth + 1)
        if not kids[j]:
            tip = 0.5 * motion.offsets[j] if motion.parents[j] >= 0 else np.array([0, 0.1, 0])
            lines.extend(
                [f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {_fmt(tip)}", f"{pad}  }}"]
            )
        lines.append(f"{pad}}}")

    emit(roots[0], 0)
    return lines


def channel_order(motion: RigMotion) -> list[int]:
    """Joints in the order their channels appear in a MOTION line (depth-first)."""
    kids = motion.children
    out: list[int] = []
    stack = [int(np.flatnonzero(motion.parents < 0)[0])]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(kids[j]))
    return out


def motion_table(motion: RigMotion) -> np.ndarray:
    """Channel values ``(F, 3 + 3J)``: root position (m), then Euler angles (degrees).

    The position is the root stub's head: the model's root minus its rotated ``ROOT_STUB``.
    """
    order = channel_order(motion)
    n_f = motion.rotations.shape[0]
    root = order[0]
    stub_head = motion.root_positions - motion.rotations[:, root] @ ROOT_STUB
    rot = motion.rotations[:, order].reshape(-1, 3, 3)
    with warnings.catch_warnings():
        # Near gimbal lock scipy warns and picks one of the equivalent angle sets; any of
        # them composes back to the same matrix, which is all a BVH needs.
        warnings.simplefilter("ignore", UserWarning)
        euler = Rotation.from_matrix(rot).as_euler(EULER_ORDER, degrees=True)
    euler = euler.reshape(n_f, -1)
    return np.concatenate([stub_head, euler], axis=1)


def bvh_text(motion: RigMotion, fps: float) -> str:
    """The whole BVH file for ``motion`` (every frame present, at ``fps`` > 0)."""
    if not fps > 0:
        raise ValueError("a BVH needs a positive frame rate")
    table = motion_table(motion)
    lines = hierarchy_lines(motion)
    lines += ["MOTION", f"Frames: {len(table)}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [_fmt(row) for row in table]
    return "\n".join(lines) + "\n"
