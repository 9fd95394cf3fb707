"""Refine speed and effect on a synthetic 720p sequence (one core).

The sequence is :func:`monocap.refine.synthetic.make_work` at 1280 x 720 (the person about
560 px tall): the default body model in a smooth motion under a random texture, and fits
jittered by about 2 degrees per body joint and 1 cm. The stage runs in a child process with
one thread for numpy's BLAS and OpenCV, so the number is what one core gives. Reported:
milliseconds per frame of the whole stage (driver, file I/O and all) and of its parts, and
the acceleration error and MPJPE of the 18 body keypoints before and after refine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

N_FRAMES = 12
SIZE = (1280, 720)


def _child(root: Path) -> dict:
    import cv2

    cv2.setNumThreads(1)
    from monocap.body import BodyParams
    from monocap.evaluate import metrics
    from monocap.io.sources import open_source
    from monocap.refine import tracking
    from monocap.refine.stage import RefineStage
    from monocap.refine.synthetic import make_work
    from monocap.stage import StageContext, run_stage

    work, truths, fits, km = make_work(root, n=N_FRAMES, size=SIZE, focal=1000.0)
    meta = work.read_meta()
    ctx = StageContext(work, meta, open_source(meta.source["path"], fps=25.0))
    stage = RefineStage(km, "default", selected=meta.selected())
    stage.tracker  # noqa: B018 - build the per-model tables outside the timing
    parts: dict[str, list[float]] = {"texture": [], "synthetic": [], "flow": [], "solve": []}
    timed = {
        "texture": ("Tracker", "texture"),
        "synthetic": ("Tracker", "synthetic"),
        "flow": (None, "flow_targets"),
        "solve": ("Tracker", "_solve"),
    }
    for key, (cls, name) in timed.items():
        owner = getattr(tracking, cls) if cls else tracking
        original = getattr(owner, name)

        def wrapped(*a, _f=original, _k=key, **kw):
            t0 = time.perf_counter()
            out = _f(*a, **kw)
            parts[_k].append(time.perf_counter() - t0)
            return out

        setattr(owner, name, wrapped)
    t0 = time.perf_counter()
    run_stage(stage, ctx, meta.selected(), force=True, progress=False)
    total = time.perf_counter() - t0
    rows = km.slices["body"]
    refined = [
        BodyParams(
            *(
                np.asarray(work.read_frame("refine", f)[k], float)
                for k in ("theta", "t", "phi", "sigma")
            )
        )
        for f in range(N_FRAMES)
    ]
    pts = [np.stack([km.keypoints(p)[rows] for p in ps]) for ps in (truths, fits, refined)]
    steps = N_FRAMES - 1  # the first frame is its fit result
    return {
        "ms_per_frame": 1000 * total / N_FRAMES,
        "ms_per_step": {k: 1000 * sum(v) / steps for k, v in parts.items()},
        "accel": [metrics.accel_error(p, pts[0]) for p in pts[1:]],
        "mpjpe": [metrics.mpjpe(p, pts[0], None) for p in pts[1:]],
        "pa_mpjpe": [metrics.pa_mpjpe(p, pts[0]) for p in pts[1:]],
    }


def run() -> list[str]:
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            [sys.executable, "-m", "bench.refine", tmp],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    r = json.loads(out.strip().splitlines()[-1])
    s = r["ms_per_step"]
    return [
        "## refine (texture-consistency tracking)",
        "",
        f"{N_FRAMES} frames at {SIZE[0]}x{SIZE[1]}, one core (child process, 1 thread).",
        "",
        "| measure | value |",
        "|---|---:|",
        f"| whole stage, ms per frame | {r['ms_per_frame']:.0f} |",
        f"| texture extraction, ms | {s['texture']:.1f} |",
        f"| synthetic image (skin + rasterise + textured render), ms | {s['synthetic']:.1f} |",
        f"| Farneback flow targets (forward + backward), ms | {s['flow']:.1f} |",
        f"| LM solve, ms | {s['solve']:.1f} |",
        f"| acceleration error, fit -> refine (mm/frame^2) | {r['accel'][0]:.1f} -> "
        f"{r['accel'][1]:.1f} ({100 * (1 - r['accel'][1] / r['accel'][0]):.0f} % less) |",
        f"| MPJPE, fit -> refine (mm) | {r['mpjpe'][0]:.1f} -> {r['mpjpe'][1]:.1f} |",
        f"| PA-MPJPE, fit -> refine (mm) | {r['pa_mpjpe'][0]:.1f} -> {r['pa_mpjpe'][1]:.1f} |",
    ]


if __name__ == "__main__":
    print(json.dumps(_child(Path(sys.argv[1]))))
