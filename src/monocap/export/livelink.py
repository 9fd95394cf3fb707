"""Per-frame ARKit blendshape weights as a Live Link Face CSV (Unreal, Blender, Maya importers).

Columns, as the Live Link Face app writes them: ``Timecode``, ``BlendShapeCount`` (61), the
52 ARKit weights in the app's order with PascalCase names, then head and eye rotations
(``HeadYaw, HeadPitch, HeadRoll, LeftEyeYaw, ...``), here in radians. Weights are clipped
to [0, 1] as ARKit's are. Timecodes are ``HH:MM:SS:FF.fff``: FF the frame within the second
at the video's rate, ``.fff`` the sub-frame fraction (zero for frames on the rate's grid).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from monocap.body import BodyModel, effective_pose, lbs
from monocap.errors import UsageError
from monocap.export.rig import rotations_to_y_up

# Live Link Face's column order (that of ARKit's ARFaceAnchor.BlendShapeLocation in the app).
LIVE_LINK_SHAPES: tuple[str, ...] = (
    "EyeBlinkLeft",
    "EyeLookDownLeft",
    "EyeLookInLeft",
    "EyeLookOutLeft",
    "EyeLookUpLeft",
    "EyeSquintLeft",
    "EyeWideLeft",
    "EyeBlinkRight",
    "EyeLookDownRight",
    "EyeLookInRight",
    "EyeLookOutRight",
    "EyeLookUpRight",
    "EyeSquintRight",
    "EyeWideRight",
    "JawForward",
    "JawRight",
    "JawLeft",
    "JawOpen",
    "MouthClose",
    "MouthFunnel",
    "MouthPucker",
    "MouthRight",
    "MouthLeft",
    "MouthSmileLeft",
    "MouthSmileRight",
    "MouthFrownLeft",
    "MouthFrownRight",
    "MouthDimpleLeft",
    "MouthDimpleRight",
    "MouthStretchLeft",
    "MouthStretchRight",
    "MouthRollLower",
    "MouthRollUpper",
    "MouthShrugLower",
    "MouthShrugUpper",
    "MouthPressLeft",
    "MouthPressRight",
    "MouthLowerDownLeft",
    "MouthLowerDownRight",
    "MouthUpperUpLeft",
    "MouthUpperUpRight",
    "BrowDownLeft",
    "BrowDownRight",
    "BrowInnerUp",
    "BrowOuterUpLeft",
    "BrowOuterUpRight",
    "CheekPuff",
    "CheekSquintLeft",
    "CheekSquintRight",
    "NoseSneerLeft",
    "NoseSneerRight",
    "TongueOut",
)
ROTATION_COLUMNS: tuple[str, ...] = (
    "HeadYaw",
    "HeadPitch",
    "HeadRoll",
    "LeftEyeYaw",
    "LeftEyePitch",
    "LeftEyeRoll",
    "RightEyeYaw",
    "RightEyePitch",
    "RightEyeRoll",
)
HEADER: tuple[str, ...] = ("Timecode", "BlendShapeCount") + LIVE_LINK_SHAPES + ROTATION_COLUMNS
# Joints whose rotations fill the rotation columns (model joint names; eye.L = subject's left).
HEAD_JOINT, LEFT_EYE, RIGHT_EYE = "head", "eye.L", "eye.R"


def column_map(expr_names: tuple[str, ...]) -> np.ndarray:
    """For each Live Link column, the index of the model's channel (``eyeBlinkLeft`` etc.)."""
    lookup = {n.lower(): e for e, n in enumerate(expr_names)}
    missing = [c for c in LIVE_LINK_SHAPES if c.lower() not in lookup]
    if missing:
        raise UsageError(
            "the body model's expressions are not the 52 ARKit blendshapes "
            f"(missing {', '.join(missing[:4])}{', ...' if len(missing) > 4 else ''}); "
            "a Live Link Face CSV needs them"
        )
    return np.asarray([lookup[c.lower()] for c in LIVE_LINK_SHAPES], np.int64)


def timecode(seconds: float, fps: float) -> str:
    """``HH:MM:SS:FF.fff`` of a time in seconds at frame rate ``fps``."""
    whole = math.floor(seconds + 1e-9)
    frames = (seconds - whole) * fps
    ff = math.floor(frames + 1e-6)
    sub = max(frames - ff, 0.0)
    h, rem = divmod(int(whole), 3600)
    m, s = divmod(rem, 60)
    return f"{h:02d}:{m:02d}:{s:02d}:{ff:02d}.{int(round(sub * 1000)) % 1000:03d}"


def yaw_pitch_roll(rot: np.ndarray) -> np.ndarray:
    """Yaw (about up), pitch (about the subject's left-right axis), roll (about forward).

    ``rot`` (F, 3, 3) in the Y-up axes; returns (F, 3) radians, intrinsic Y-X-Z.
    """
    return Rotation.from_matrix(rot).as_euler("YXZ")


def rotation_columns(model: BodyModel, theta: np.ndarray) -> np.ndarray:
    """(F, 9) radians: head rotation in the camera-facing frame, eyes relative to the head."""
    names = model.joint_names
    out = np.zeros((len(theta), 9))
    if HEAD_JOINT not in names:
        return out
    eff = np.stack([effective_pose(model, th) for th in np.asarray(theta, np.float64)])
    rot = rotations_to_y_up(lbs.rodrigues(eff.reshape(-1, 3)).reshape(eff.shape[:2] + (3, 3)))
    chain = []
    j = names.index(HEAD_JOINT)
    while j >= 0:
        chain.append(j)
        j = int(model.parents[j])
    glob = np.broadcast_to(np.eye(3), (len(theta), 3, 3))
    for k in reversed(chain):
        glob = glob @ rot[:, k]
    out[:, 0:3] = yaw_pitch_roll(glob)
    for col, eye in ((3, LEFT_EYE), (6, RIGHT_EYE)):
        if eye in names:
            out[:, col : col + 3] = yaw_pitch_roll(rot[:, names.index(eye)])
    return out


def livelink_csv(
    model: BodyModel, frames: np.ndarray, sigma: np.ndarray, theta: np.ndarray, fps: float
) -> str:
    """The CSV text: one row per frame of ``frames`` (F,) source indices at ``fps``.

    ``sigma`` (F, E) expression weights in the model's channel order, ``theta`` (F, J, 3).
    Times count from the first exported frame.
    """
    cols = column_map(tuple(model.expr_names))
    weights = np.clip(np.asarray(sigma, np.float64)[:, cols], 0.0, 1.0)
    rots = rotation_columns(model, theta)
    times = (np.asarray(frames) - frames[0]) / fps
    lines = [",".join(HEADER)]
    count = len(LIVE_LINK_SHAPES) + len(ROTATION_COLUMNS)
    for t, w, r in zip(times, weights, rots, strict=True):
        values = ",".join(f"{x:.6f}" for x in np.concatenate([w, r]))
        lines.append(f"{timecode(float(t), fps)},{count},{values}")
    return "\n".join(lines) + "\n"
