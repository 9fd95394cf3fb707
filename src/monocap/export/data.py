"""``.json`` / ``.npz``: per-frame 3D joints, 2D keypoints and parameters for any consumer.

Unlike the animation formats these stay in monocap's own camera coordinates (metres, OpenCV
axes) and source-image pixels, so they line up with the video. Fields (both formats):

==================  ==============================  ==========================================
frames              (F,) int64                      source frame indices present
time                (F,) float64, seconds           ``frame / fps`` (frame index when fps is 0)
gaps                (G,) int64                      selected frames without a result
joints3d            (F, J, 3) float32, metres       posed joint heads, camera coordinates
keypoints3d         (F, K, 3) float32, metres       the model's keypoints (body, hands, feet, face)
keypoints2d         (F, K, 2) float32, pixels       keypoints3d projected with the work dir's camera
theta / t           (F, J, 3) radians / (F, 3) m    pose (axis-angle) and root translation
phi                 (S,) float32                    the sequence's shape
sigma               (F, E) float32                  expression weights (ARKit channel names)
reproj_px           (F, G) float32, pixels          the stage's mean reprojection error per group
==================  ==============================  ==========================================

plus ``joint_names``, ``keypoint_names`` (``group/name``), ``expr_names``,
``reproj_groups``, ``camera`` (fx, fy, cx, cy), ``fps`` and ``stage``.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from monocap.body import BodyModel, posed_joints
from monocap.body.keypoints import point_set, points_forward
from monocap.camera import Intrinsics
from monocap.export.sequence import StageSequence

# Version of the .json / .npz export layout (docs/export.md).
EXPORT_VERSION = 1


def keypoint_names(model: BodyModel, groups: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{g}/{n}" for g in groups for n in model.keypoints[g].names)


def project(points: np.ndarray, cam: Intrinsics) -> np.ndarray:
    """Pinhole projection ``(..., 3)`` metres -> ``(..., 2)`` pixels (nan behind the camera)."""
    z = points[..., 2]
    safe = np.where(z > 1e-9, z, np.nan)
    return np.stack(
        [cam.fx * points[..., 0] / safe + cam.cx, cam.fy * points[..., 1] / safe + cam.cy], axis=-1
    )


def export_arrays(
    model: BodyModel, seq: StageSequence, cam: Intrinsics, fps: float | None = None
) -> dict[str, np.ndarray]:
    """Every field of the module's table, as arrays; ``fps`` overrides the sequence's."""
    groups = tuple(g for g in model.keypoints)
    joints = seq.field("joints")
    if joints is None or joints.shape[1:] != (model.n_joints, 3):
        joints = np.stack([posed_joints(model, seq.params(i)) for i in range(len(seq))])
    pts = point_set(model, groups)
    kp3 = np.stack([points_forward(model, seq.params(i), pts) for i in range(len(seq))])
    fps = float(seq.fps if fps is None else fps)
    out: dict[str, np.ndarray] = {
        "schema_version": np.int64(EXPORT_VERSION),
        "stage": np.asarray(seq.stage),
        "fps": np.float64(fps),
        "frames": np.asarray(seq.frames, np.int64),
        "time": seq.frames / fps if fps > 0 else seq.frames.astype(np.float64),
        "gaps": np.asarray(seq.gaps, np.int64),
        "joint_names": np.asarray(model.joint_names),
        "keypoint_names": np.asarray(keypoint_names(model, groups)),
        "expr_names": np.asarray(model.expr_names, dtype=np.str_),
        "joints3d": joints.astype(np.float32),
        "keypoints3d": kp3.astype(np.float32),
        "keypoints2d": project(kp3, cam).astype(np.float32),
        "theta": seq.theta.astype(np.float32),
        "t": seq.t.astype(np.float32),
        "phi": seq.shape().astype(np.float32),
        "sigma": seq.sigma.astype(np.float32),
        "camera": np.asarray([cam.fx, cam.fy, cam.cx, cam.cy], np.float64),
    }
    reproj = seq.field("reproj_px")
    if reproj is not None:
        out["reproj_px"] = reproj.astype(np.float32)
        out["reproj_groups"] = np.asarray(seq.names("reproj_groups"))
    return out


def _rounded(a: np.ndarray, digits: int) -> Any:
    """Nested lists with floats rounded (nan -> None, since JSON has no nan)."""
    if a.dtype.kind == "f":
        r = np.round(a.astype(np.float64), digits)
        return np.where(np.isfinite(r), r, None).tolist()
    return a.tolist()


def json_document(arrays: dict[str, np.ndarray], failed: dict[int, str]) -> dict[str, Any]:
    """The JSON layout: sequence-wide fields on top, then one object per frame."""
    per_frame_fields = (
        "joints3d",
        "keypoints3d",
        "keypoints2d",
        "theta",
        "t",
        "sigma",
        "reproj_px",
    )
    top = {
        k: _rounded(np.asarray(v), 6)
        for k, v in arrays.items()
        if k not in per_frame_fields and k not in ("frames", "time")
    }
    top["failed"] = {str(k): v for k, v in failed.items()}
    top["units"] = {
        "3d": "metres, camera coordinates (x right, y down, z forward)",
        "2d": "pixels of the source image",
        "rotations": "radians, axis-angle",
    }
    frames = []
    for i, index in enumerate(arrays["frames"]):
        rec: dict[str, Any] = {"frame": int(index), "time": float(arrays["time"][i])}
        for k in per_frame_fields:
            if k in arrays:
                rec[k] = _rounded(arrays[k][i], 3 if k == "keypoints2d" else 6)
        frames.append(rec)
    top["per_frame"] = frames
    return top


def json_text(arrays: dict[str, np.ndarray], failed: dict[int, str]) -> str:
    return json.dumps(json_document(arrays, failed), separators=(",", ":")) + "\n"
