"""The whole pipeline (`monocap run`: detect, fit, refine) against its networks alone.

A synthetic 720p clip from `monocap synth` (gesture motion, front view, MP4; made by
`pipeline.synth`) goes through the three stages in this process (`monocap.pipeline`, what
`monocap run` calls); every network call (``OnnxModel.infer``) is timed on the way. The
ratio says how much the pipeline costs on top of the networks it cannot do without. Needs
the default networks (`monocap models fetch`).
"""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path

N_FRAMES = 24


def run() -> list[str]:
    from monocap import pipeline
    from monocap.nets.onnx_model import OnnxModel

    spans: list[float] = []
    original = OnnxModel.infer

    def timed(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            spans.append(time.perf_counter() - t0)

    seconds: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        clip, work = Path(tmp) / "clip", Path(tmp) / "work"
        options = pipeline.SynthOptions(frames=N_FRAMES, size="1280x720", format="mp4", seed=1)
        pipeline.synth(clip, options)
        video = next(clip.glob("*.mp4"))
        OnnxModel.infer = timed
        try:
            steps = {
                "detect": lambda: pipeline.detect(
                    video, work, pipeline.DetectOptions(intrinsics=clip / "camera.json")
                ),
                "fit": lambda: pipeline.fit(work),
                "refine": lambda: pipeline.refine(work),
            }
            for name, step in steps.items():
                t0 = time.perf_counter()
                summary = step()
                seconds[name] = time.perf_counter() - t0
                if summary.failed:
                    raise RuntimeError(f"{name}: frames failed: {summary.failed}")
        finally:
            OnnxModel.infer = original
    total = sum(seconds.values())
    nets = sum(spans)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines = [
        "## pipeline (`monocap run`: detect + fit + refine)",
        "",
        f"{N_FRAMES} frames of a synthetic 1280x720 MP4 (`monocap synth --seed 1`), in one "
        "process.",
        "",
        "| stage | s | frames/s |",
        "|---|---:|---:|",
    ]
    lines += [f"| {k} | {v:.1f} | {N_FRAMES / v:.1f} |" for k, v in seconds.items()]
    lines += [
        f"| whole pipeline | {total:.1f} | {N_FRAMES / total:.1f} |",
        f"| networks alone (sum of infer calls) | {nets:.1f} | {N_FRAMES / nets:.1f} |",
        "",
        f"Pipeline / networks: {total / nets:.2f}x. Peak memory (max RSS of this process, "
        f"synth included): {peak:.0f} MB.",
    ]
    return lines
