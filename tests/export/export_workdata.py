"""Work directories with fit-like results made from the default body model and known params.

Shared by tests/export and tests/viz/test_overlay.py. The source is a folder of small PNG
frames, so render can read it back; each ``fit/NNNNNN.npz`` has the fields the fit stage
writes (theta, t, phi, sigma, joint_names, expr_names, joints, keypoints, ...).
"""

from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np

from monocap.body import load_body_model, point_set, points_forward, posed_joints
from monocap.body.model import BodyModel, BodyParams
from monocap.camera import Intrinsics
from monocap.io.sources import open_source
from monocap.io.workdir import SCHEMA_VERSION, WorkDir

SIZE = (160, 120)  # W, H pixels
CAMERA = Intrinsics(110.0, 110.0, 80.0, 60.0, "test")


@functools.lru_cache(maxsize=1)
def default_model() -> BodyModel:
    return load_body_model()


def known_params(model: BodyModel, i: int, seed: int = 0) -> BodyParams:
    """A moving pose: every joint bent a little (fingers too), expressions in [0, 1]."""
    rng = np.random.default_rng(seed + 1000 * i)
    theta = rng.normal(scale=0.12, size=(model.n_joints, 3))
    theta[0] = [0.1 * np.sin(0.3 * i), 0.5 + 0.1 * i, 0.05]  # turn the body as time goes on
    t = np.array([0.05 * np.sin(0.5 * i), 0.1, 3.2 + 0.02 * i])
    phi = np.linspace(-0.5, 0.5, model.n_shape)  # one shape for the whole sequence
    sigma = rng.uniform(0.0, 1.0, size=model.n_expr)
    return BodyParams(theta, t, phi, sigma)


def fit_record(model: BodyModel, params: BodyParams, index: int) -> dict[str, np.ndarray]:
    groups = tuple(model.keypoints)
    kp = points_forward(model, params, point_set(model, groups))
    starts = np.cumsum([0] + [len(model.keypoints[g].names) for g in groups])
    return {
        "schema_version": np.int64(SCHEMA_VERSION),
        "stage": np.asarray("fit"),
        "frame_index": np.int64(index),
        "fingerprint": np.asarray("0" * 32),
        "theta": params.theta.astype(np.float32),
        "t": params.t.astype(np.float32),
        "phi": params.phi.astype(np.float32),
        "sigma": params.sigma.astype(np.float32),
        "joint_names": np.asarray(model.joint_names),
        "expr_names": np.asarray(model.expr_names),
        "joints": posed_joints(model, params).astype(np.float32),
        "keypoints": kp.astype(np.float32),
        "keypoint_groups": np.asarray(groups),
        "keypoint_starts": starts.astype(np.int64),
        "reproj_groups": np.asarray(groups),
        "reproj_px": np.full(len(groups), 1.5, np.float32),
        "converged": np.asarray(True),
        "projection": np.asarray("perspective"),
        "camera": np.asarray([CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy]),
        "model": np.asarray(model.name),
    }


def make_work(
    root: Path,
    n_frames: int = 6,
    present: list[int] | None = None,
    failed: dict[int, str] | None = None,
    fps: float = 25.0,
    stage: str = "fit",
    video: bool = False,
) -> WorkDir:
    """A work directory over ``n_frames`` frames with ``stage`` results.

    The source is a folder of PNGs, or with ``video`` a Motion-JPEG AVI at ``fps``.
    ``present`` (default all) are the frames with a result; ``failed`` get a failure record.
    """
    model = default_model()
    frames = [
        np.full((SIZE[1], SIZE[0], 3), (40 + 20 * i % 200, 90, 140), np.uint8)
        for i in range(n_frames)
    ]
    if video:
        root.mkdir(parents=True, exist_ok=True)
        path = root / "clip.avi"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, SIZE)
        for img in frames:
            writer.write(img)
        writer.release()
        src = open_source(str(path))
    else:
        frames_dir = root / "frames"
        frames_dir.mkdir(parents=True, exist_ok=True)
        for i, img in enumerate(frames):
            cv2.imwrite(str(frames_dir / f"img{i:03d}.png"), img)
        src = open_source(str(frames_dir), fps=fps)
    work = WorkDir(root / "work")
    work.init(src.info, CAMERA, {"start": 0, "end": None, "step": 1})
    for i in range(n_frames) if present is None else present:
        work.write_frame(stage, i, fit_record(model, known_params(model, i), i))
    for i, msg in (failed or {}).items():
        work.write_failure(stage, i, msg)
    return work
