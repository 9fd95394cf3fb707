"""monocap from Python: detect, fit and refine a clip, read the results, score them.

    python examples/python_api.py [SOURCE] [WORK]

SOURCE defaults to the bundled synthetic clip (examples/synthetic/frames, 25 fps, with its
camera), WORK to a temporary folder. The same files as
``monocap run SOURCE --out WORK --fps 25 --intrinsics examples/synthetic/camera.json``.
"""

from __future__ import annotations

import logging
import sys
import tempfile
from pathlib import Path

from monocap import pipeline
from monocap.io.workdir import WorkDir

HERE = Path(__file__).resolve().parent


def main(source: Path, work: Path) -> pipeline.RunSummary:
    detect = pipeline.DetectOptions(fps=25.0, intrinsics=HERE / "synthetic" / "camera.json")
    fit = pipeline.FitOptions(shape_frames=4)  # every option of `monocap fit`, by name
    refine = pipeline.RefineOptions(vertices=800)
    summary = pipeline.run(source, work, detect, fit, refine)
    for stage in summary.stages:
        print(f"{stage.stage}: {stage.computed} computed, {len(stage.failed)} failed")

    # Each stage's results: one .npz per frame, fields in docs/format.md.
    results = WorkDir(work)
    first = results.frame_indices("refine")[0]
    rec = results.read_frame("refine", first)
    print(f"frame {first}: theta {rec['theta'].shape}, t = {rec['t'].round(2)} m")

    # `monocap eval WORK`: the figures that need no ground truth, in WORK/eval-self.json.
    own = pipeline.evaluate(work).scores["stages"]["refine"]
    print(
        f"refine: body 2D distance to detections {own['reprojection_px']['body']['median']:.1f} px"
    )
    return summary


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    src = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "synthetic" / "frames"
    with tempfile.TemporaryDirectory() as tmp:
        main(src, Path(sys.argv[2]) if len(sys.argv) > 2 else Path(tmp) / "work")
