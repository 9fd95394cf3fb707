"""Export and overlay speeds: every `monocap export` format and `monocap render` at 720p.

A temporary work directory holds 30 frames of fit-like results made from the default body
model with known parameters (a standing person 3.2 m from a 1280 x 720 camera, about 500 px
tall), and 30 flat 720p PNG frames as the source.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from monocap.body import load_body_model, posed_joints
from monocap.body.model import BodyParams
from monocap.camera import default_intrinsics
from monocap.export.target import export_work
from monocap.export.video import render_work
from monocap.io.sources import open_source
from monocap.io.workdir import SCHEMA_VERSION, WorkDir

N_FRAMES = 30
SIZE = (1280, 720)


def _work(root: Path, model) -> WorkDir:
    frames = root / "frames"
    frames.mkdir()
    img = np.full((SIZE[1], SIZE[0], 3), (70, 90, 110), np.uint8)
    for i in range(N_FRAMES):
        cv2.imwrite(str(frames / f"{i:04d}.png"), img)
    src = open_source(str(frames), fps=30.0)
    work = WorkDir(root / "work")
    work.init(src.info, default_intrinsics(*SIZE), {"start": 0, "end": None, "step": 1})
    rng = np.random.default_rng(0)
    for i in range(N_FRAMES):
        theta = rng.normal(scale=0.1, size=(model.n_joints, 3))
        p = BodyParams(
            theta,
            np.array([0.0, 0.1, 3.2]),
            np.zeros(model.n_shape),
            rng.uniform(0, 1, model.n_expr),
        )
        work.write_frame(
            "fit",
            i,
            {
                # The head fields of a current record: export reads only current results.
                "schema_version": np.int64(SCHEMA_VERSION),
                "stage": np.asarray("fit"),
                "frame_index": np.int64(i),
                "fingerprint": np.asarray("0" * 32),
                "theta": p.theta.astype(np.float32),
                "t": p.t.astype(np.float32),
                "phi": p.phi.astype(np.float32),
                "sigma": p.sigma.astype(np.float32),
                "joint_names": np.asarray(model.joint_names),
                "joints": posed_joints(model, p).astype(np.float32),
            },
        )
    return work


def _timed(fn) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _size(paths) -> float:
    return sum(Path(p).stat().st_size for p in paths) / 1e6


def run() -> list[str]:
    model = load_body_model()
    lines = [
        "## Export and overlays",
        "",
        f"{N_FRAMES} frames of the default body model ({model.n_vertices} vertices, "
        f"{model.n_joints} joints, {model.n_expr} expressions); render at "
        f"{SIZE[0]} x {SIZE[1]}.",
        "",
        "| output | total (s) | per frame (ms) | size (MB) |",
        "|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        work = _work(root, model)
        for ext in ("glb", "bvh", "csv", "json", "npz", "obj", "ply"):
            secs, res = _timed(lambda e=ext: export_work(work.root, root / f"o.{e}", model))
            lines.append(
                f"| export .{ext} | {secs:.2f} | {1000 * secs / N_FRAMES:.1f} | "
                f"{_size(res.files):.2f} |"
            )
        for label, kw in (
            ("render .mp4", {}),
            ("render .mp4 --side-view --keypoints", {"side_view": True, "keypoints": True}),
        ):
            secs, res = _timed(lambda k=kw: render_work(work.root, root / "o.mp4", model, **k))
            lines.append(
                f"| {label} | {secs:.2f} | {1000 * secs / N_FRAMES:.1f} | "
                f"{_size([res.target]):.2f} |"
            )
    return lines
