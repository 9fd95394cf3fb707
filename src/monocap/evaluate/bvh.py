"""BVH motion files, retargeted onto the body model through a joint-name map.

A BVH file holds a skeleton (offsets, Euler channels) and frames of channel values. We take
its joints' *global* rotations relative to the BVH rest pose and give each mapped model
joint the same global rotation, corrected by the rotation that turns the model's rest bone
direction onto the BVH's (BVH rest poses are usually a T-pose; ours has the arms 45 degrees
down). Model joints the map leaves out keep their parent's orientation. The BVH world is
taken to be Y up with the character facing +Z at rest (CMU, Mixamo, most exporters).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monocap.body import BodyModel, rest_joints
from monocap.errors import BadGroundTruth, UsageError
from monocap.evaluate.motion import Motion, posable_joints
from monocap.io.paths import existing

log = logging.getLogger(__name__)

# BVH (Y up, facing +Z) to model axes (x subject's left, y down, z back).
BVH_TO_MODEL = np.diag([1.0, -1.0, -1.0])

# CMU / Mixamo style names -> model joints (a "prefix:" such as "mixamorig:" is ignored).
DEFAULT_JOINT_MAP: dict[str, str] = {
    "Hips": "root",
    "LeftUpLeg": "upperleg01.L",
    "LeftLeg": "lowerleg01.L",
    "LeftFoot": "foot.L",
    "RightUpLeg": "upperleg01.R",
    "RightLeg": "lowerleg01.R",
    "RightFoot": "foot.R",
    "Spine": "spine04",
    "Spine1": "spine02",
    "Spine2": "spine01",
    "Neck": "neck01",
    "Head": "head",
    "LeftShoulder": "clavicle.L",
    "LeftArm": "upperarm01.L",
    "LeftForeArm": "lowerarm01.L",
    "LeftHand": "wrist.L",
    "RightShoulder": "clavicle.R",
    "RightArm": "upperarm01.R",
    "RightForeArm": "lowerarm01.R",
    "RightHand": "wrist.R",
}


CHANNEL_NAMES = frozenset(f"{a}{kind}" for a in "XYZ" for kind in ("position", "rotation"))


@dataclass(frozen=True)
class BvhData:
    """A parsed BVH: joint ``names``, ``parents (N,)`` (-1 root), ``offsets (N, 3)``,
    per-joint channel names, ``values (F, C)`` and the frame time in seconds."""

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    values: np.ndarray
    frame_time: float


def parse_bvh(text: str) -> BvhData:
    """Parse BVH text (raises :class:`BadGroundTruth` on a malformed file)."""
    tokens = text.split()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    i = 0
    try:
        if tokens[0] != "HIERARCHY":
            raise ValueError("no HIERARCHY section")
        i = 1
        pending = -1  # the joint whose "{" comes next; -2 for an End Site
        while tokens[i] != "MOTION":
            tok = tokens[i]
            if tok in ("ROOT", "JOINT"):
                names.append(tokens[i + 1].split(":")[-1])
                parents.append(stack[-1] if stack else -1)
                offsets.append([0.0, 0.0, 0.0])
                channels.append(())
                pending = len(names) - 1
                i += 2
            elif tok == "End":
                pending = -2
                i += 2
            elif tok == "{":
                stack.append(pending)
                i += 1
            elif tok == "}":
                stack.pop()
                i += 1
            elif tok == "OFFSET":
                if stack[-1] >= 0:
                    offsets[stack[-1]] = [float(v) for v in tokens[i + 1 : i + 4]]
                i += 4
            elif tok == "CHANNELS":
                n = int(tokens[i + 1])
                if not 0 <= n <= 6 or stack[-1] < 0:
                    raise ValueError(f"CHANNELS {n} (0 to 6, in a joint)")
                chans = tuple(tokens[i + 2 : i + 2 + n])
                unknown = [c for c in chans if c not in CHANNEL_NAMES]
                if unknown or len(chans) != n:
                    raise ValueError(f"unknown channel {unknown[0] if unknown else '(missing)'}")
                channels[stack[-1]] = chans
                i += 2 + n
            else:
                raise ValueError(f"unexpected token {tok!r}")
        if not names or stack:
            raise ValueError("no joints, or unbalanced braces")
        if tokens[i + 1] != "Frames:" or tokens[i + 3 : i + 5] != ["Frame", "Time:"]:
            raise ValueError("MOTION must start with 'Frames: N' and 'Frame Time: T'")
        n_frames = int(tokens[i + 2])
        frame_time = float(tokens[i + 5])
        if n_frames < 1:
            raise ValueError(f"Frames: {n_frames} (needs at least 1)")
        if not (np.isfinite(frame_time) and frame_time > 0):
            raise ValueError(f"Frame Time: {frame_time} (needs a positive number of seconds)")
        n_ch = sum(len(c) for c in channels)
        if len(tokens) - (i + 6) != n_frames * n_ch:
            raise ValueError(
                f"{n_frames} frames of {n_ch} channels need {n_frames * n_ch} values, "
                f"the file has {len(tokens) - (i + 6)}"
            )
        values = np.asarray(tokens[i + 6 :], dtype=np.float64).reshape(n_frames, n_ch)
        if not np.all(np.isfinite(values)):
            raise ValueError("motion values must be finite numbers")
    except (IndexError, ValueError) as err:
        raise BadGroundTruth(f"not a readable BVH file ({err})") from err
    return BvhData(
        tuple(names),
        np.asarray(parents, np.int64),
        np.asarray(offsets),
        tuple(channels),
        values,
        frame_time,
    )


def _axis_rotation(axis: str, degrees: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations about x, y or z by ``degrees (F,)``."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis]
    k = 3 - i - j
    out[:, k, k] = 1.0
    out[:, i, i], out[:, j, j] = c, c
    out[:, i, j], out[:, j, i] = -s, s
    return out


def global_rotations(bvh: BvhData) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and joint the global rotation ``(F, N, 3, 3)`` (BVH axes, rest = identity)
    and the root position ``(F, 3)`` (BVH units)."""
    n_f, n = bvh.values.shape[0], len(bvh.names)
    local = np.tile(np.eye(3), (n_f, n, 1, 1))
    root_pos = np.zeros((n_f, 3))
    col = 0
    for j, chans in enumerate(bvh.channels):
        for ch in chans:
            v = bvh.values[:, col]
            col += 1
            if ch.endswith("position"):
                if j == 0:  # positions of other joints (rare) only restate their offsets
                    root_pos[:, "XYZ".index(ch[0])] = v
            elif ch.endswith("rotation"):
                # Channels compose in the order listed (intrinsic rotations).
                local[:, j] = local[:, j] @ _axis_rotation(ch[0], v)
    glob = np.empty_like(local)
    for j in range(n):  # parents precede children in a BVH file
        p = bvh.parents[j]
        glob[:, j] = local[:, j] if p < 0 else glob[:, p] @ local[:, j]
    return glob, root_pos


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation ``(3, 3)`` taking direction ``a`` onto direction ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return cv2.Rodrigues(np.pi * perp / np.linalg.norm(perp))[0]
    return cv2.Rodrigues(axis / s * np.arctan2(s, c))[0]


def read_joint_map(path: Path | None) -> dict[str, str]:
    if path is None:
        return dict(DEFAULT_JOINT_MAP)
    path = existing(path, "joint map")
    try:
        mapping = json.loads(Path(path).read_text())
    except (OSError, ValueError, RecursionError) as err:
        raise UsageError(f"cannot read the joint map {path}: {err}") from err
    if not isinstance(mapping, dict) or not all(isinstance(v, str) for v in mapping.values()):
        raise UsageError(f"the joint map {path} must be a JSON object of joint names")
    return {str(k).split(":")[-1]: v for k, v in mapping.items()}


def retarget(
    model: BodyModel, bvh: BvhData, mapping: dict[str, str], n_frames: int, fps: float
) -> Motion:
    """The BVH motion on the model: ``n_frames`` at ``fps`` (nearest BVH frames)."""
    pairs = {model.joint(m): bvh.names.index(b) for b, m in mapping.items() if b in bvh.names}
    if model.joint("root") not in pairs:
        raise UsageError("the joint map must map some BVH joint to the model's 'root'")
    times = np.arange(n_frames) / fps
    pick = np.clip(
        np.rint(times / max(bvh.frame_time, 1e-6)).astype(int), 0, bvh.values.shape[0] - 1
    )
    glob_b, root_pos = global_rotations(
        BvhData(bvh.names, bvh.parents, bvh.offsets, bvh.channels, bvh.values[pick], bvh.frame_time)
    )
    # Rest positions of both skeletons (model axes) to correct rest-pose differences.
    rest_b = np.zeros((len(bvh.names), 3))
    for j in range(len(bvh.names)):
        p = bvh.parents[j]
        rest_b[j] = bvh.offsets[j] if p < 0 else rest_b[p] + bvh.offsets[j]
    rest_b = rest_b @ BVH_TO_MODEL.T
    rest_m = rest_joints(model, np.zeros(model.n_shape))
    mapped_child: dict[int, int] = {}
    for jm in pairs:
        a = model.parents[jm]
        while a >= 0 and a not in pairs:
            a = model.parents[a]
        if a >= 0 and a not in mapped_child:
            mapped_child[a] = jm
    correction = {jm: np.eye(3) for jm in pairs}
    for jm, child in mapped_child.items():
        d_model = rest_m[child] - rest_m[jm]
        d_bvh = rest_b[pairs[child]] - rest_b[pairs[jm]]
        if np.linalg.norm(d_model) > 1e-6 and np.linalg.norm(d_bvh) > 1e-9:
            correction[jm] = _rotation_between(d_model, d_bvh)
    c = BVH_TO_MODEL
    theta = np.zeros((n_frames, model.n_joints, 3))
    glob_m = np.tile(np.eye(3), (n_frames, model.n_joints, 1, 1))
    allowed = set(posable_joints(model).tolist()) | {model.joint("root")}
    for j in range(model.n_joints):  # parents precede children in the model too
        p = model.parents[j]
        parent = glob_m[:, p] if p >= 0 else np.tile(np.eye(3), (n_frames, 1, 1))
        if j in pairs and j in allowed:
            glob_m[:, j] = c @ glob_b[:, pairs[j]] @ c.T @ correction[j]
        else:
            glob_m[:, j] = parent
        rel = np.transpose(parent, (0, 2, 1)) @ glob_m[:, j]
        theta[:, j] = [cv2.Rodrigues(r)[0].reshape(3) for r in rel]
    # Scale BVH units to metres by the legs' length (hip to ankle), else assume centimetres.
    leg_b = [pairs.get(model.joint(n)) for n in ("upperleg01.L", "foot.L")]
    if None not in leg_b:
        scale = np.linalg.norm(rest_m[model.joint("foot.L")] - rest_m[model.joint("upperleg01.L")])
        scale /= max(np.linalg.norm(rest_b[leg_b[1]] - rest_b[leg_b[0]]), 1e-9)
    else:
        scale = 0.01
    pos = (root_pos - root_pos[:1]) @ c.T * scale
    return Motion("bvh", theta, np.zeros(n_frames), pos, np.zeros((n_frames, model.n_expr)))


def load_bvh_motion(
    model: BodyModel, path: Path, joint_map: Path | None, n_frames: int, fps: float
) -> Motion:
    """Read a BVH file and retarget ``n_frames`` of it at ``fps`` (see :func:`retarget`)."""
    path = existing(path, "BVH file")
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise UsageError(f"cannot read the BVH file {path}: {err}") from err
    except UnicodeDecodeError as err:
        raise BadGroundTruth(f"{path}: not a BVH file (binary content)") from err
    try:
        bvh = parse_bvh(text)
    except BadGroundTruth as err:
        raise BadGroundTruth(f"{path}: {err}") from err
    log.info(
        "BVH %s: %d joints, %d frames at %.1f fps",
        path,
        len(bvh.names),
        bvh.values.shape[0],
        1.0 / max(bvh.frame_time, 1e-6),
    )
    return retarget(model, bvh, read_joint_map(joint_map), n_frames, fps)
