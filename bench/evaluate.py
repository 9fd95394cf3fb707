"""Synthetic ground truth and scoring: `monocap synth` rendering and `monocap eval` speed.

Renders a gesture sequence at 640 x 360 and 1280 x 720 in this process and times the
frames (skinning, rasterising, texturing, shading, compositing, blur and noise) against the
rasteriser call alone on the same meshes; then scores the ground truth against itself
through the work-directory reader, as `monocap eval` does.
"""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path

N_FRAMES = 12


def _render_speed(model, size: tuple[int, int]) -> dict[str, float]:
    from monocap.body import skin_mesh
    from monocap.evaluate.synth import (
        SynthSettings,
        frame_params,
        ground_truth,
        prepare,
        render_frames,
    )
    from monocap.render import crop_window, project_points, rasterize

    settings = SynthSettings(frames=N_FRAMES, width=size[0], height=size[1], seed=1)
    t0 = time.perf_counter()
    prep = prepare(model, settings)
    t_prepare = time.perf_counter() - t0
    t0 = time.perf_counter()
    gt = ground_truth(model, prep)
    t_gt = time.perf_counter() - t0
    t0 = time.perf_counter()
    frames = list(render_frames(model, prep))
    t_render = time.perf_counter() - t0
    raster = 0.0
    for f in range(N_FRAMES):
        verts = skin_mesh(model, frame_params(model, prep.scene, prep.motion, f))
        window = crop_window(project_points(verts, prep.scene.camera), size, margin=2)
        t0 = time.perf_counter()
        rasterize(verts, model.faces, prep.scene.camera, window, cull_backfaces=True)
        raster += time.perf_counter() - t0
    assert len(frames) == N_FRAMES and gt["keypoints"].shape[0] == N_FRAMES
    return {"prepare": t_prepare, "gt": t_gt, "render": t_render, "raster": raster}


def _eval_speed(model) -> float:
    from monocap.evaluate.groundtruth import load_ground_truth, write_gt
    from monocap.evaluate.predictions import load_predictions
    from monocap.evaluate.score import evaluate
    from monocap.evaluate.synth import SynthSettings, ground_truth, prepare
    from monocap.io.npz import write_npz

    n = 120
    gt = ground_truth(model, prepare(model, SynthSettings(frames=n, seed=2)))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "clip").mkdir()
        write_gt(root / "clip", gt)
        (root / "work" / "fit").mkdir(parents=True)
        for f in range(n):
            write_npz(
                root / "work" / "fit" / f"{f:06d}.npz",
                {
                    "keypoints": gt["keypoints"][f],
                    "keypoint_groups": gt["keypoint_groups"],
                    "keypoint_starts": gt["keypoint_starts"],
                    "camera": gt["camera"],
                },
            )
        t0 = time.perf_counter()
        truth = load_ground_truth(root / "clip")
        evaluate(truth, load_predictions(root / "work", "fit", truth.frames))
        return (time.perf_counter() - t0) / n


def run() -> list[str]:
    from monocap.body import load_body_model

    model = load_body_model()
    lines = [
        "## Synthetic ground truth and evaluation (`monocap synth`, `monocap eval`)",
        "",
        f"A {N_FRAMES}-frame gesture sequence rendered in-process; the baseline is the "
        "rasteriser alone on the same meshes (the rest is skinning, texture, shading, "
        "compositing, blur and noise).",
        "",
        "| image | scene set-up (texture, background) | ground truth, ms/frame | "
        "render, frames/s | rasteriser alone, frames/s | render / rasteriser |",
        "|---|---|---|---|---|---|",
    ]
    for size in ((640, 360), (1280, 720)):
        t = _render_speed(model, size)
        lines.append(
            f"| {size[0]}x{size[1]} | {t['prepare'] * 1000:.0f} ms | "
            f"{t['gt'] / N_FRAMES * 1000:.1f} | {N_FRAMES / t['render']:.1f} | "
            f"{N_FRAMES / t['raster']:.1f} | {t['render'] / t['raster']:.1f} |"
        )
    per_frame = _eval_speed(model)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines += [
        "",
        f"`monocap eval` (reading 120 fit files and scoring them): "
        f"{per_frame * 1000:.2f} ms per frame. Peak RSS of this process: {peak:.0f} MB.",
    ]
    return lines
