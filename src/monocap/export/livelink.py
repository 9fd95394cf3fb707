"""Per-frame ARKit blendshape weights as a Live Link Face CSV (Unreal, Blender, Maya importers).

Columns, as the Live Link Face app writes them: ``Timecode``, ``BlendShapeCount`` (61), the
52 ARKit weights in the app's order with PascalCase names, then head and eye rotations
(``HeadYaw, HeadPitch, HeadRoll, LeftEyeYaw, ...``), here in radians. Weights are clipped
to [0, 1] as ARKit's are. Timecodes follow the app: time of day ``HH:MM:SS:FF.fff`` counted
at 60 frames per second whatever the video's rate, ``.fff`` the fraction of that frame (a
25 fps video's second frame is ``00:00:00:02.400``); the time of day of the first frame is
``start`` (default midnight, since a video file does not reliably say when it was shot).

The eye columns are what the app derives from ARKit's eye transforms. monocap has the eye
blendshapes instead, so a look weight turns the eye by ``EYE_LOOK_RAD`` per unit
(``yaw = (lookOut - lookIn) * EYE_LOOK_RAD`` for the left eye, mirrored for the right,
``pitch = (lookDown - lookUp) * EYE_LOOK_RAD``), composed with the eye joint's own rotation
when the fit turned it. Angles use ARKit's face axes (x to the face's left, y up, z out of
the face): yaw about y (positive towards the face's left), pitch about x (positive down).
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
# Live Link Face counts timecode frames at 60 per second (its fractional frame carries the rest).
TIMECODE_RATE = 60.0
# Eye rotation per unit of an eyeLook* weight: 30 degrees, about the largest gaze angle at
# which ARKit's look weights still respond (a convention: ARKit does not publish one).
EYE_LOOK_RAD = math.radians(30.0)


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


def timecode(seconds: float, fps: float = TIMECODE_RATE) -> str:
    """``HH:MM:SS:FF.fff`` of a time of day in seconds, frames counted at ``fps``."""
    whole = math.floor(seconds + 1e-9)
    frames = (seconds - whole) * fps
    ff = math.floor(frames + 1e-6)
    sub = max(frames - ff, 0.0)
    h, rem = divmod(int(whole) % 86400, 3600)
    m, s = divmod(rem, 60)
    return f"{h:02d}:{m:02d}:{s:02d}:{ff:02d}.{int(round(sub * 1000)) % 1000:03d}"


def parse_time_of_day(text: str) -> float:
    """Seconds after midnight of ``HH:MM:SS`` or ``HH:MM:SS.sss``; UsageError otherwise."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError(text)
        h, m, sec = int(parts[0]), int(parts[1]), float(parts[2])
    except ValueError as err:
        raise UsageError(f"--timecode-start {text!r}: use HH:MM:SS or HH:MM:SS.sss") from err
    if not (0 <= h < 24 and 0 <= m < 60 and 0 <= sec < 60):
        raise UsageError(f"--timecode-start {text!r}: not a time of day")
    return 3600 * h + 60 * m + sec


def yaw_pitch_roll(rot: np.ndarray) -> np.ndarray:
    """Yaw (about up), pitch (about the subject's left-right axis), roll (about forward).

    ``rot`` (F, 3, 3) in the Y-up axes; returns (F, 3) radians, intrinsic Y-X-Z.
    """
    return Rotation.from_matrix(rot).as_euler("YXZ")


def look_rotations(model: BodyModel, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right eye rotations ``(F, 3, 3)`` (face axes) from the eyeLook* weights.

    ``sigma`` (F, E) in the model's channel order; weights are clipped to [0, 1] first.
    """
    lookup = {n.lower(): e for e, n in enumerate(model.expr_names)}
    sig = np.clip(np.asarray(sigma, np.float64), 0.0, 1.0)

    def w(name: str) -> np.ndarray:
        e = lookup.get(name.lower())
        return sig[:, e] if e is not None else np.zeros(len(sig))

    out = []
    for side, outward in (("Left", 1.0), ("Right", -1.0)):
        # Looking out turns the left eye towards the face's left (+yaw), the right eye right.
        yaw = outward * (w(f"eyeLookOut{side}") - w(f"eyeLookIn{side}")) * EYE_LOOK_RAD
        pitch = (w(f"eyeLookDown{side}") - w(f"eyeLookUp{side}")) * EYE_LOOK_RAD
        out.append(Rotation.from_euler("YXZ", np.stack([yaw, pitch, 0 * yaw], 1)).as_matrix())
    return out[0], out[1]


def rotation_columns(
    model: BodyModel, theta: np.ndarray, sigma: np.ndarray | None = None
) -> np.ndarray:
    """(F, 9) radians: head rotation in the camera-facing frame, eyes relative to the head.

    The eyes combine the eye joints' rotations with the eyeLook* weights of ``sigma``
    (F, E) when given (module docstring).
    """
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
    looks = look_rotations(model, sigma) if sigma is not None else (None, None)
    for col, eye, look in ((3, LEFT_EYE, looks[0]), (6, RIGHT_EYE, looks[1])):
        eye_rot = rot[:, names.index(eye)] if eye in names else np.tile(np.eye(3), (len(out), 1, 1))
        if look is not None:
            eye_rot = eye_rot @ look
        out[:, col : col + 3] = yaw_pitch_roll(eye_rot)
    return out


def livelink_csv(
    model: BodyModel,
    frames: np.ndarray,
    sigma: np.ndarray,
    theta: np.ndarray,
    fps: float,
    start: float = 0.0,
) -> str:
    """The CSV text: one row per frame of ``frames`` (F,) source indices at ``fps``.

    ``sigma`` (F, E) expression weights in the model's channel order, ``theta`` (F, J, 3);
    ``start`` the time of day (seconds) of the first exported frame.
    """
    cols = column_map(tuple(model.expr_names))
    weights = np.clip(np.asarray(sigma, np.float64)[:, cols], 0.0, 1.0)
    rots = rotation_columns(model, theta, sigma)
    times = start + (np.asarray(frames) - frames[0]) / fps
    lines = [",".join(HEADER)]
    count = len(LIVE_LINK_SHAPES) + len(ROTATION_COLUMNS)
    for t, w, r in zip(times, weights, rots, strict=True):
        values = ",".join(f"{x:.6f}" for x in np.concatenate([w, r]))
        lines.append(f"{timecode(float(t))},{count},{values}")
    return "\n".join(lines) + "\n"
