"""Reader of the CMU motion capture files (one ``NNN.npz`` per subject, 21-joint skeleton).

Format (see the data folder's README): world axes Y up, the rest pose facing +Z with the
subject's left at +X, metres, 24 fps. Joint positions are stored float16 root-relative plus a
float32 root; rotations are world-orientation quaternions (w, x, y, z) per joint.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monocap.errors import BadGroundTruth

CMU_JOINTS: tuple[str, ...] = (
    "hip", "abdomen", "chest", "neck", "head",
    "lCollar", "lShldr", "lForeArm", "lHand",
    "rCollar", "rShldr", "rForeArm", "rHand",
    "lButtock", "lThigh", "lShin", "lFoot",
    "rButtock", "rThigh", "rShin", "rFoot",
)  # fmt: skip
CMU_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19,
)  # fmt: skip

_CLIP_NAME = re.compile(r"^(\d{1,3})_(\d{1,3})$")


@dataclass(frozen=True)
class CmuClip:
    """One take of one subject.

    ``positions (F, J, 3) float64`` world joint positions in metres (J = 21, :data:`CMU_JOINTS`),
    ``rotations (F, J, 4) float64`` unit world-orientation quaternions (w, x, y, z),
    ``rest_positions (J, 3)`` and ``rest_rotations (J, 4)`` the bind pose (hip at the origin),
    ``limb_lengths (J,)`` metres along each joint's local +X to its bone tail, ``fps`` frames/s.
    """

    name: str
    subject: str
    positions: np.ndarray
    rotations: np.ndarray
    rest_positions: np.ndarray
    rest_rotations: np.ndarray
    limb_lengths: np.ndarray
    fps: float


def parse_clip_name(name: str) -> tuple[str, str]:
    """``"102_01"`` or ``"2_1"`` -> (``"102"``, ``"102_01"``): the subject and the stored name."""
    m = _CLIP_NAME.match(name.strip())
    if m is None:
        raise BadGroundTruth(f"not a CMU clip name (SUBJECT_TAKE, e.g. 02_01): {name!r}")
    subject = f"{int(m.group(1)):03d}"
    return subject, f"{int(m.group(1)):02d}_{int(m.group(2)):02d}"


def subject_file(data_dir: Path, subject: str) -> Path:
    """The file of a subject in the CMU data folder."""
    return Path(data_dir) / f"{int(subject):03d}.npz"


def clip_names(path: Path) -> list[str]:
    """The take names stored in one subject file."""
    with np.load(path, allow_pickle=False) as d:
        return [str(n) for n in d["clip_names"]]


def load_clip(data_dir: Path, name: str) -> CmuClip:
    """Load take ``name`` (``"SUBJECT_TAKE"``) from the CMU data folder ``data_dir``."""
    subject, stored = parse_clip_name(name)
    path = subject_file(data_dir, subject)
    if not path.is_file():
        raise BadGroundTruth(f"no CMU file for subject {subject}: {path}")
    try:
        with np.load(path, allow_pickle=False) as d:
            names = [str(n) for n in d["clip_names"]]
            if stored not in names:
                raise BadGroundTruth(f"subject {subject} has no take {name!r}")
            c = names.index(stored)
            a, b = (int(x) for x in d["clip_starts"][c : c + 2])
            root = d["root"][a:b].astype(np.float64)
            positions = d["positions"][a:b].astype(np.float64) + root[:, None, :]
            rotations = d["rotations"][a:b].astype(np.float64)
            rotations /= np.linalg.norm(rotations, axis=-1, keepdims=True)
            return CmuClip(
                name=stored,
                subject=subject,
                positions=positions,
                rotations=rotations,
                rest_positions=d["rest_positions"].astype(np.float64),
                rest_rotations=d["rest_rotations"].astype(np.float64),
                limb_lengths=d["limb_lengths"].astype(np.float64),
                fps=float(d["fps"]),
            )
    except (OSError, KeyError, ValueError) as err:
        raise BadGroundTruth(f"cannot read CMU file {path}: {err}") from err
